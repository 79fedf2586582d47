//! The garment → hub wire format of mocapd: one UDP datagram carries a batch of IMU and IR
//! proximity samples from one garment node (Xiao & Zarar's garment streams "over WiFi UDP";
//! each sample holds the 10 IMU channels and 1 IR channel of the paper's per-segment input).
//!
//! [`decode`] checks a received datagram completely and returns a [`DatagramView`] that
//! borrows it, or a [`DecodeError`] saying what was wrong; [`DatagramWriter`], [`encode`] and
//! [`encode_to_vec`] build datagrams. docs/protocol.md is the normative description, with the
//! byte layout, the CRC, time and sequence semantics and test vectors for other languages.
//!
//! ```
//! use mocap_protocol::{decode, encode_to_vec, BatchHeader, Sample, Slot, SlotLimits};
//!
//! let header = BatchHeader {
//!     garment_id: 7,
//!     node_id: 3,
//!     sequence: u32::MAX, // the next datagram carries 0
//!     timestamp_us: 12_000_000,
//!     sample_period_us: 10_000, // 100 Hz
//! };
//! let right_upper_arm = Sample {
//!     slot: Slot { segment: 6, imu: 0 },
//!     tick: 2, // taken 2 × 10 ms after the header timestamp
//!     accelerometer: [0.1, -0.2, 9.8],
//!     gyroscope: [0.0, 0.5, -0.25],
//!     magnetometer: [22.0, 5.5, -41.0],
//!     temperature: 31.5,
//!     ir_proximity: Some(4.5),
//! };
//! let bytes = encode_to_vec(&header, &[right_upper_arm])?;
//!
//! let view = decode(&bytes, &SlotLimits::default())?;
//! assert_eq!(view.header(), &header);
//! let sample = view.samples().next().unwrap();
//! assert_eq!(sample, right_upper_arm);
//! assert_eq!(view.header().sample_time_us(sample.tick), 12_020_000);
//!
//! // A corrupted byte is caught by the CRC and labelled for the malformed-datagram metrics.
//! let mut corrupted = bytes.clone();
//! corrupted[40] ^= 0x10;
//! let error = decode(&corrupted, &SlotLimits::default()).unwrap_err();
//! assert_eq!(error.reason(), "crc");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Design decision: a fixed little-endian layout with a CRC, not serde or bincode
//!
//! The encoder that matters most is firmware written in C on a microcontroller, which must
//! produce these bytes exactly; a serde format's bytes are defined by a Rust library's
//! version, not by a document. So every field has a fixed offset, size and type (little-endian,
//! as the ARM and ESP32 parts in garments are, so firmware copies its `float`s out as they
//! are), a datagram's size follows from its sample count alone, and there is no framing,
//! varint or optional field to get wrong. Fields need no alignment: the decoder copies each
//! one out of the byte slice, so it reads any receive buffer and never panics. The CRC-32
//! (IEEE, as zlib computes it, available in every language) catches the corruption UDP's
//! optional 16-bit checksum lets through, and the decoder rejects unknown versions, reserved
//! bits and non-finite values rather than guessing. Decoding allocates nothing and checks
//! everything up front, so the view's accessors are infallible.
#![deny(missing_docs)]

mod decode;
mod encode;
mod error;
mod layout;
mod sequence;
mod types;

pub use decode::{DatagramView, Samples, decode};
pub use encode::{DatagramWriter, encode, encode_to_vec};
pub use error::{DecodeError, EncodeError, LimitsError, ReservedField};
pub use layout::{
    CRC_LEN, HEADER_LEN, MAGIC, MAX_DATAGRAM_LEN, MAX_SAMPLES, MIN_DATAGRAM_LEN, SAMPLE_LEN,
    VERSION, datagram_len,
};
pub use sequence::sequence_gap;
pub use types::{Axis, BatchHeader, Sample, SampleField, Slot, SlotLimits};
