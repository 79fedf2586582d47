//! Sequence-number arithmetic for the wrapping 32-bit datagram counter.

/// How many datagrams `current` lies after `previous` on a node's wrapping 32-bit counter, by
/// serial-number arithmetic (RFC 1982): the difference taken modulo 2³², read as signed.
///
/// `1` is the next datagram in order, `0` a duplicate, `n > 1` means `n − 1` datagrams are
/// missing (or still in flight), and a negative value a datagram that arrives late. The
/// reading is unambiguous while the two lie less than 2³¹ datagrams apart — at 100 datagrams/s,
/// eight months.
///
/// ```
/// use mocap_protocol::sequence_gap;
/// assert_eq!(sequence_gap(u32::MAX, 0), 1); // the counter wrapped: still the next one
/// assert_eq!(sequence_gap(10, 13), 3);      // 11 and 12 are missing
/// assert_eq!(sequence_gap(13, 12), -1);     // 12 arrived after 13
/// ```
pub fn sequence_gap(previous: u32, current: u32) -> i32 {
    // The cast reinterprets the modular difference as two's complement, which is the point.
    current.wrapping_sub(previous) as i32
}

#[cfg(test)]
mod tests {
    use super::sequence_gap;

    #[test]
    fn gaps_read_across_the_wrap_in_both_directions() {
        assert_eq!(sequence_gap(5, 5), 0);
        assert_eq!(sequence_gap(u32::MAX - 1, 2), 4);
        assert_eq!(sequence_gap(2, u32::MAX - 1), -4);
        assert_eq!(sequence_gap(0, 1 << 31), i32::MIN);
        assert_eq!(sequence_gap(0, (1 << 31) - 1), i32::MAX);
    }
}
