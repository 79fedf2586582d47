//! Each malformed case gives exactly the typed error, with the data, that the document
//! promises; each encoder failure likewise; and the reason labels cover every case.

mod common;

use common::reseal;
use mocap_protocol::{
    Axis, BatchHeader, DatagramWriter, DecodeError, EncodeError, HEADER_LEN, MAX_DATAGRAM_LEN,
    MAX_SAMPLES, MIN_DATAGRAM_LEN, ReservedField, SAMPLE_LEN, Sample, SampleField, Slot,
    SlotLimits, datagram_len, decode, encode, encode_to_vec,
};

const HEADER: BatchHeader = BatchHeader {
    garment_id: 0x0102,
    node_id: 3,
    sequence: 41,
    timestamp_us: 5_000_000,
    sample_period_us: 10_000,
};

fn reading(segment: u8, imu: u8) -> Sample {
    Sample {
        slot: Slot { segment, imu },
        tick: 1,
        accelerometer: [0.25, -0.5, 9.75],
        gyroscope: [0.125, 0.0, -1.5],
        magnetometer: [21.0, -3.5, -42.0],
        temperature: 30.5,
        ir_proximity: Some(6.0),
    }
}

/// Three valid samples, the last one at `(12, 1)`, the corner of the default skeleton.
fn valid() -> Vec<u8> {
    encode_to_vec(&HEADER, &[reading(0, 0), reading(6, 1), reading(12, 1)]).unwrap()
}

/// `valid()` altered by `edit`, with its CRC rewritten so that the later checks are reached.
fn altered(edit: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut bytes = valid();
    edit(&mut bytes);
    reseal(&mut bytes);
    bytes
}

fn sample_offset(index: usize) -> usize {
    HEADER_LEN + index * SAMPLE_LEN
}

fn decode_default(bytes: &[u8]) -> Result<(), DecodeError> {
    decode(bytes, &SlotLimits::default()).map(|_| ())
}

/// Every malformed case the decoder distinguishes, with the error it must produce.
fn malformed_cases() -> Vec<(&'static str, Vec<u8>, DecodeError)> {
    let len = valid().len();
    vec![
        ("empty", vec![], DecodeError::Short { len: 0, min: 32 }),
        (
            "31 bytes",
            valid()[..31].to_vec(),
            DecodeError::Short { len: 31, min: 32 },
        ),
        (
            "jumbo",
            vec![0; MAX_DATAGRAM_LEN + 1],
            DecodeError::Long {
                len: 1473,
                max: 1472,
            },
        ),
        (
            "magic",
            altered(|b| b[..4].copy_from_slice(b"MOCQ")),
            DecodeError::Magic { found: *b"MOCQ" },
        ),
        (
            "version",
            altered(|b| b[4] = 2),
            DecodeError::Version {
                found: 2,
                supported: 1,
            },
        ),
        (
            "truncated sample",
            altered(|b| b.truncate(len - 8)),
            DecodeError::Length {
                sample_count: 3,
                expected: len,
                got: len - 8,
            },
        ),
        (
            "count too high",
            altered(|b| b[24] = 4),
            DecodeError::Length {
                sample_count: 4,
                expected: len + SAMPLE_LEN,
                got: len,
            },
        ),
        (
            "crc",
            {
                let mut b = valid();
                b[sample_offset(1) + 5] ^= 0x80;
                b
            },
            DecodeError::Crc {
                stored: u32::from_le_bytes(valid()[len - 4..].try_into().unwrap()),
                computed: {
                    let mut b = valid();
                    b[sample_offset(1) + 5] ^= 0x80;
                    crc32fast::hash(&b[..len - 4])
                },
            },
        ),
        (
            "header reserved",
            altered(|b| b[27] = 0x80),
            DecodeError::Reserved {
                location: ReservedField::Header,
                bits: 0x8000,
            },
        ),
        (
            "zero period",
            altered(|b| b[20..24].fill(0)),
            DecodeError::ZeroPeriod,
        ),
        (
            "sample flags reserved",
            altered(|b| b[sample_offset(2) + 3] |= 0x04),
            DecodeError::Reserved {
                location: ReservedField::SampleFlags { sample: 2 },
                bits: 0x04,
            },
        ),
        (
            "segment out of range",
            altered(|b| b[sample_offset(2)] = 13),
            DecodeError::Slot {
                sample: 2,
                slot: Slot {
                    segment: 13,
                    imu: 1,
                },
                limits: SlotLimits::default(),
            },
        ),
        (
            "imu out of range",
            altered(|b| b[sample_offset(1) + 1] = 2),
            DecodeError::Slot {
                sample: 1,
                slot: Slot { segment: 6, imu: 2 },
                limits: SlotLimits::default(),
            },
        ),
        (
            "NaN gyroscope.y",
            altered(|b| {
                let at = sample_offset(1) + 16 + 4;
                b[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
            }),
            DecodeError::NonFinite {
                sample: 1,
                field: SampleField::Gyroscope(Axis::Y),
                bits: f32::NAN.to_bits(),
            },
        ),
        (
            "infinite IR",
            altered(|b| {
                let at = sample_offset(0) + 44;
                b[at..at + 4].copy_from_slice(&f32::NEG_INFINITY.to_le_bytes());
            }),
            DecodeError::NonFinite {
                sample: 0,
                field: SampleField::IrProximity,
                bits: f32::NEG_INFINITY.to_bits(),
            },
        ),
    ]
}

#[test]
fn each_malformed_case_gives_its_typed_error() {
    assert_eq!(decode_default(&valid()), Ok(()));
    for (name, bytes, expected) in malformed_cases() {
        assert_eq!(decode_default(&bytes), Err(expected), "case {name}");
    }
}

#[test]
fn reasons_are_unique_and_every_one_is_produced_by_some_case() {
    let mut listed = DecodeError::REASONS.to_vec();
    listed.sort_unstable();
    listed.dedup();
    assert_eq!(
        listed.len(),
        DecodeError::REASONS.len(),
        "duplicate reason labels"
    );

    let mut produced: Vec<&str> = malformed_cases()
        .iter()
        .map(|(_, _, e)| e.reason())
        .collect();
    produced.sort_unstable();
    produced.dedup();
    assert_eq!(produced, listed);
}

#[test]
fn messages_name_what_was_wrong() {
    let messages: Vec<String> = malformed_cases()
        .iter()
        .map(|(_, _, e)| e.to_string())
        .collect();
    let expect = [
        "31 bytes, the smallest valid datagram has 32",
        "3 samples announced, so 176 bytes expected, got 168",
        "sample 1: gyroscope.y is not finite (NaN)",
        "sample 2: segment 13 IMU 1 is out of range (13 segments × 2 IMUs)",
    ];
    for fragment in expect {
        assert!(
            messages.iter().any(|m| m.contains(fragment)),
            "no message contains {fragment:?}: {messages:#?}"
        );
    }
}

#[test]
fn an_absent_ir_reading_is_not_checked_and_decodes_as_absent() {
    let mut without_ir = reading(0, 0);
    without_ir.ir_proximity = None;
    let mut bytes = encode_to_vec(&HEADER, &[without_ir]).unwrap();
    let at = sample_offset(0) + 44;
    assert_eq!(&bytes[at..at + 4], &[0; 4], "absent IR is written as +0.0");
    bytes[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    reseal(&mut bytes);
    let view = decode(&bytes, &SlotLimits::default()).unwrap();
    assert_eq!(view.sample(0).unwrap().ir_proximity, None);
}

#[test]
fn slot_limits_come_from_the_caller() {
    let bytes = valid();
    let one_imu = SlotLimits::new(13, 1).unwrap();
    assert!(matches!(
        decode(&bytes, &one_imu),
        Err(DecodeError::Slot { sample: 1, .. })
    ));
    let fifteen = SlotLimits::new(15, 2).unwrap();
    assert_eq!(decode(&bytes, &fifteen).unwrap().len(), 3);
}

#[test]
fn a_keepalive_without_samples_is_valid() {
    let bytes = encode_to_vec(&HEADER, &[]).unwrap();
    assert_eq!(bytes.len(), MIN_DATAGRAM_LEN);
    let view = decode(&bytes, &SlotLimits::default()).unwrap();
    assert!(view.is_empty());
    assert_eq!(view.samples().next(), None);
    assert_eq!(
        view.crc(),
        u32::from_le_bytes(bytes[28..].try_into().unwrap())
    );
}

#[test]
fn the_encoder_refuses_what_no_receiver_would_accept() {
    let full = vec![reading(0, 0); MAX_SAMPLES + 1];
    assert_eq!(
        encode_to_vec(&HEADER, &full),
        Err(EncodeError::TooManySamples { count: 31, max: 30 })
    );
    let mut nan = reading(0, 0);
    nan.magnetometer[2] = f32::INFINITY;
    assert_eq!(
        encode_to_vec(&HEADER, &[reading(0, 0), nan]),
        Err(EncodeError::NonFinite {
            sample: 1,
            field: SampleField::Magnetometer(Axis::Z),
            bits: f32::INFINITY.to_bits(),
        })
    );
    let stopped = BatchHeader {
        sample_period_us: 0,
        ..HEADER
    };
    assert_eq!(encode_to_vec(&stopped, &[]), Err(EncodeError::ZeroPeriod));
}

#[test]
fn a_failed_encode_leaves_the_buffer_untouched() {
    let mut buffer = [0xAA; 100];
    assert_eq!(
        encode(&HEADER, &[reading(0, 0); 2], &mut buffer),
        Err(EncodeError::BufferTooSmall {
            needed: datagram_len(2),
            got: 100
        })
    );
    let mut nan = reading(0, 0);
    nan.temperature = f32::NAN;
    assert!(encode(&HEADER, &[nan], &mut buffer).is_err());
    assert!(buffer.iter().all(|&b| b == 0xAA));
}

#[test]
fn the_writer_fills_a_small_buffer_then_reports_it_full() {
    let mut buffer = [0; 140]; // room for two samples: 28 + 2 × 48 + 4 = 128
    let mut writer = DatagramWriter::new(&mut buffer, HEADER).unwrap();
    writer.push(&reading(0, 0)).unwrap();
    let mut nan = reading(3, 0);
    nan.accelerometer[0] = f32::NAN;
    assert!(matches!(
        writer.push(&nan),
        Err(EncodeError::NonFinite { sample: 1, .. })
    ));
    assert!(!writer.is_full());
    writer.push(&reading(1, 0)).unwrap();
    assert!(writer.is_full());
    assert_eq!(
        writer.push(&reading(2, 0)),
        Err(EncodeError::BufferTooSmall {
            needed: 176,
            got: 140
        })
    );
    assert_eq!(writer.len(), 2);
    let bytes = writer.finish().to_vec();
    assert_eq!(
        bytes,
        encode_to_vec(&HEADER, &[reading(0, 0), reading(1, 0)]).unwrap()
    );
    assert_eq!(
        DatagramWriter::new(&mut [0; 31], HEADER).unwrap_err(),
        EncodeError::BufferTooSmall {
            needed: 32,
            got: 31
        }
    );
}
