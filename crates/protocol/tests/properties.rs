//! Property tests: the decoder never panics on any input, rejects every corruption the CRC
//! must catch, upholds its promises on whatever it accepts, and inverts the encoder exactly.

mod common;

use common::{batch_within, reseal};
use mocap_protocol::{
    BatchHeader, DecodeError, MAGIC, MAX_DATAGRAM_LEN, Sample, SlotLimits, VERSION, datagram_len,
    decode, encode_to_vec,
};
use proptest::prelude::*;

fn any_limits() -> impl Strategy<Value = SlotLimits> {
    (1..=256u16, 1..=256u16).prop_map(|(segments, imus)| SlotLimits::new(segments, imus).unwrap())
}

/// What a successful decode promises: every slot inside the limits, every present value
/// finite, a non-zero period, and a size that matches the sample count.
fn assert_view_invariants(bytes: &[u8], limits: &SlotLimits) {
    if let Ok(view) = decode(bytes, limits) {
        assert_eq!(bytes.len(), datagram_len(view.len()));
        assert_ne!(view.header().sample_period_us, 0);
        assert_eq!(view.samples().len(), view.len());
        for sample in &view {
            assert!(limits.contains(sample.slot));
            let mut values = vec![sample.temperature];
            values.extend(sample.accelerometer);
            values.extend(sample.gyroscope);
            values.extend(sample.magnetometer);
            values.extend(sample.ir_proximity);
            assert!(values.iter().all(|v| v.is_finite()), "{sample:?}");
        }
    }
}

/// Every field of `a` and `b` equal to the bit (so −0.0 ≠ +0.0 and NaN payloads would count).
fn assert_bit_exact(a: &Sample, b: &Sample) {
    let bits = |s: &Sample| {
        let mut bits: Vec<u32> = [s.accelerometer, s.gyroscope, s.magnetometer]
            .iter()
            .flatten()
            .map(|v| v.to_bits())
            .collect();
        bits.push(s.temperature.to_bits());
        bits.push(s.ir_proximity.map_or(u32::MAX, f32::to_bits));
        bits
    };
    assert_eq!((a.slot, a.tick), (b.slot, b.tick));
    assert_eq!(a.ir_proximity.is_some(), b.ir_proximity.is_some());
    assert_eq!(bits(a), bits(b));
}

#[derive(Debug, Clone)]
enum Mutation {
    FlipBit { index: usize, bit: u8 },
    SetByte { index: usize, value: u8 },
    Truncate { len: usize },
    Append { tail: Vec<u8> },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), 0..8u8).prop_map(|(index, bit)| Mutation::FlipBit { index, bit }),
        (any::<usize>(), any::<u8>()).prop_map(|(index, value)| Mutation::SetByte { index, value }),
        any::<usize>().prop_map(|len| Mutation::Truncate { len }),
        proptest::collection::vec(any::<u8>(), 1..64).prop_map(|tail| Mutation::Append { tail }),
    ]
}

fn apply(bytes: &mut Vec<u8>, mutation: &Mutation) {
    let len = bytes.len();
    match mutation {
        Mutation::FlipBit { index, bit } => bytes[index % len] ^= 1 << bit,
        Mutation::SetByte { index, value } => bytes[index % len] = *value,
        Mutation::Truncate { len: new_len } => bytes.truncate(new_len % len),
        Mutation::Append { tail } => bytes.extend(tail),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn random_bytes_never_panic(
        bytes in proptest::collection::vec(any::<u8>(), 0..1600),
        limits in any_limits(),
        with_prefix in any::<bool>(),
    ) {
        let mut bytes = bytes;
        if with_prefix && bytes.len() >= 5 {
            // Get past the magic and version checks, so the deeper ones see random input too.
            bytes[..4].copy_from_slice(&MAGIC);
            bytes[4] = VERSION;
        }
        assert_view_invariants(&bytes, &limits);
        // Random bytes essentially never carry a matching CRC-32.
        prop_assert!(decode(&bytes, &limits).is_err());
    }

    #[test]
    fn mutated_datagrams_never_panic_and_keep_the_view_promises(
        (header, samples) in batch_within(SlotLimits::default()),
        mutations in proptest::collection::vec(mutation(), 1..4),
        resealed in any::<bool>(),
        limits in any_limits(),
    ) {
        let mut bytes = encode_to_vec(&header, &samples).unwrap();
        for mutation in &mutations {
            if !bytes.is_empty() {
                apply(&mut bytes, mutation);
            }
        }
        if resealed {
            reseal(&mut bytes);
        }
        assert_view_invariants(&bytes, &limits);
    }

    #[test]
    fn every_single_bit_error_is_rejected(
        (header, samples) in batch_within(SlotLimits::default()),
        index in any::<usize>(),
        bit in 0..8u8,
    ) {
        let mut bytes = encode_to_vec(&header, &samples).unwrap();
        let index = index % bytes.len();
        bytes[index] ^= 1 << bit;
        // CRC-32 detects every single-bit error; a flip in the magic, version or count byte
        // is caught even earlier, under its own reason.
        let error = decode(&bytes, &SlotLimits::UNRESTRICTED).unwrap_err();
        prop_assert!(DecodeError::REASONS.contains(&error.reason()));
    }

    #[test]
    fn encode_then_decode_gives_back_every_field_bit_exactly(
        (header, samples) in batch_within(SlotLimits::default()),
    ) {
        let bytes = encode_to_vec(&header, &samples).unwrap();
        prop_assert_eq!(bytes.len(), datagram_len(samples.len()));
        prop_assert!(bytes.len() <= MAX_DATAGRAM_LEN);

        let view = decode(&bytes, &SlotLimits::default()).unwrap();
        prop_assert_eq!(view.header(), &header);
        prop_assert_eq!(view.len(), samples.len());
        for (index, sent) in samples.iter().enumerate() {
            assert_bit_exact(&view.sample(index).unwrap(), sent);
        }
        for (received, sent) in view.samples().zip(&samples) {
            assert_bit_exact(&received, sent);
        }
        for (received, sent) in view.samples().rev().zip(samples.iter().rev()) {
            assert_bit_exact(&received, sent);
        }
        prop_assert!(view.sample(samples.len()).is_none());

        // Re-encoding what was decoded reproduces the datagram byte for byte.
        let decoded: Vec<Sample> = view.samples().collect();
        let header_again: BatchHeader = *view.header();
        prop_assert_eq!(encode_to_vec(&header_again, &decoded).unwrap(), bytes);
    }
}
