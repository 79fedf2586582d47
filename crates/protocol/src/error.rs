//! Typed errors of decoding, encoding and slot limits.

use std::fmt;

use crate::layout::{MAGIC, MAX_SAMPLES};
use crate::types::{SampleField, Slot, SlotLimits};

/// Why a datagram was rejected. Checks run in this order, so the first defect is reported:
/// size, magic, version, length, CRC, header values, then each sample in turn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// Fewer bytes than a header and a CRC.
    #[error("datagram too short: {len} bytes, the smallest valid datagram has {min}")]
    Short {
        /// Bytes received.
        len: usize,
        /// Bytes of the smallest valid datagram.
        min: usize,
    },
    /// More bytes than one MTU's UDP payload.
    #[error("datagram too long: {len} bytes, the largest valid datagram has {max}")]
    Long {
        /// Bytes received.
        len: usize,
        /// Bytes of the largest valid datagram.
        max: usize,
    },
    /// The first four bytes are not `MOCP`: not a mocapd garment datagram at all.
    #[error("bad magic {found:02x?}, expected {MAGIC:02x?} (\"MOCP\")")]
    Magic {
        /// The first four bytes received.
        found: [u8; 4],
    },
    /// A protocol version this decoder does not read.
    #[error("unknown protocol version {found}, this decoder reads version {supported}")]
    Version {
        /// The version byte received.
        found: u8,
        /// The version this decoder reads.
        supported: u8,
    },
    /// The datagram's size does not match the sample count its header announces.
    #[error(
        "length mismatch: {sample_count} samples announced, so {expected} bytes expected, got {got}"
    )]
    Length {
        /// Sample count from the header.
        sample_count: u16,
        /// Bytes a datagram with that many samples has.
        expected: usize,
        /// Bytes received.
        got: usize,
    },
    /// The CRC-32 at the end does not match the bytes before it.
    #[error("CRC mismatch: datagram carries {stored:#010x}, its bytes hash to {computed:#010x}")]
    Crc {
        /// CRC-32 stored in the last four bytes.
        stored: u32,
        /// CRC-32 of the bytes before them.
        computed: u32,
    },
    /// A sample period of 0 µs, which leaves tick offsets meaningless.
    #[error("sample period is 0 µs")]
    ZeroPeriod,
    /// Bits that version 1 reserves are set.
    #[error("reserved bits set in {location}: {bits:#06x}")]
    Reserved {
        /// Which reserved field.
        location: ReservedField,
        /// The reserved bits that were set.
        bits: u16,
    },
    /// A sample names a slot outside the receiver's skeleton.
    #[error(
        "sample {sample}: {slot} is out of range ({} segments × {} IMUs)",
        limits.segments(),
        limits.imus_per_segment()
    )]
    Slot {
        /// Index of the sample in the datagram.
        sample: usize,
        /// The slot it names.
        slot: Slot,
        /// The limits it was checked against.
        limits: SlotLimits,
    },
    /// A sample field holds NaN or ±∞.
    #[error("sample {sample}: {field} is not finite ({})", f32::from_bits(*bits))]
    NonFinite {
        /// Index of the sample in the datagram.
        sample: usize,
        /// The offending field.
        field: SampleField,
        /// Its raw IEEE-754 bits (kept as bits so the error stays `Eq`).
        bits: u32,
    },
}

impl DecodeError {
    /// Every [`reason`](Self::reason) label, so metrics can register one counter per reason
    /// before the first malformed datagram arrives.
    pub const REASONS: [&'static str; 10] = [
        "short",
        "long",
        "magic",
        "version",
        "length",
        "crc",
        "period",
        "reserved",
        "slot",
        "non_finite",
    ];

    /// A stable short label of the variant, for metrics (`malformed_total{reason="crc"}`).
    /// Labels never change meaning; new variants get new labels.
    pub fn reason(&self) -> &'static str {
        match self {
            Self::Short { .. } => "short",
            Self::Long { .. } => "long",
            Self::Magic { .. } => "magic",
            Self::Version { .. } => "version",
            Self::Length { .. } => "length",
            Self::Crc { .. } => "crc",
            Self::ZeroPeriod => "period",
            Self::Reserved { .. } => "reserved",
            Self::Slot { .. } => "slot",
            Self::NonFinite { .. } => "non_finite",
        }
    }
}

/// Which reserved field of a datagram had bits set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ReservedField {
    /// The header's reserved `u16` at offset 26.
    Header,
    /// Bits 1–7 of a sample's flags byte.
    SampleFlags {
        /// Index of the sample in the datagram.
        sample: usize,
    },
}

impl fmt::Display for ReservedField {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Header => f.write_str("the header's reserved field"),
            Self::SampleFlags { sample } => write!(f, "sample {sample}'s flags"),
        }
    }
}

/// Why a batch could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// The batch holds more samples than one datagram can carry.
    #[error("batch of {count} samples does not fit one datagram, which holds at most {max}")]
    TooManySamples {
        /// Samples in the batch.
        count: usize,
        /// Most samples a datagram carries.
        max: usize,
    },
    /// The caller's buffer is smaller than the datagram.
    #[error("buffer of {got} bytes is too small, the datagram needs {needed}")]
    BufferTooSmall {
        /// Bytes the datagram needs.
        needed: usize,
        /// Bytes the buffer has.
        got: usize,
    },
    /// The header's sample period is 0 µs.
    #[error("sample period is 0 µs")]
    ZeroPeriod,
    /// A sample field holds NaN or ±∞, which no receiver would accept.
    #[error("sample {sample}: {field} is not finite ({})", f32::from_bits(*bits))]
    NonFinite {
        /// Index of the sample in the batch.
        sample: usize,
        /// The offending field.
        field: SampleField,
        /// Its raw IEEE-754 bits.
        bits: u32,
    },
}

impl EncodeError {
    pub(crate) fn too_many(count: usize) -> Self {
        Self::TooManySamples {
            count,
            max: MAX_SAMPLES,
        }
    }
}

/// [`SlotLimits::new`] was given a count outside 1..=256.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "slot limits of {segments} segments × {imus_per_segment} IMUs: each count must be in 1..=256"
)]
pub struct LimitsError {
    /// The segment count given.
    pub segments: u16,
    /// The IMU count given.
    pub imus_per_segment: u16,
}
