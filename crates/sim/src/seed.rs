//! Reproducible random streams: every random choice of a trial derives from the trial's
//! seed and a label, so adding a new random effect never shifts the values of the others.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A named, independent random stream for `(seed, label, index)`.
///
/// The label is hashed with FNV-1a (stable across platforms and Rust versions, unlike
/// `std`'s `DefaultHasher`) and mixed with the seed through SplitMix64.
pub fn stream(seed: u64, label: &str, index: u64) -> ChaCha8Rng {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in label.as_bytes() {
        hash ^= u64::from(*byte);
        hash = hash.wrapping_mul(0x0100_0000_01b3);
    }
    let mixed = splitmix64(seed ^ splitmix64(hash ^ splitmix64(index)));
    ChaCha8Rng::seed_from_u64(mixed)
}

fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    x ^ (x >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn streams_are_reproducible_and_independent() {
        let a1: u64 = stream(7, "gyro", 3).random();
        let a2: u64 = stream(7, "gyro", 3).random();
        let b: u64 = stream(7, "gyro", 4).random();
        let c: u64 = stream(7, "accel", 3).random();
        let d: u64 = stream(8, "gyro", 3).random();
        assert_eq!(a1, a2);
        assert_ne!(a1, b);
        assert_ne!(a1, c);
        assert_ne!(a1, d);
    }
}
