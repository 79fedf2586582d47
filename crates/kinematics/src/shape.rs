//! The one error every per-segment, per-IMU or per-joint slice argument can have.

/// A slice argument does not have one entry per segment, IMU or joint of the skeleton.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("`{argument}` has {actual} entries where the skeleton needs {expected}")]
pub struct LengthMismatch {
    /// The argument's name (`q_earth_sensor`).
    pub argument: &'static str,
    /// Entries the skeleton needs.
    pub expected: usize,
    /// Entries given.
    pub actual: usize,
}

/// `Ok` when `actual == expected`.
pub(crate) fn check_len(
    argument: &'static str,
    expected: usize,
    actual: usize,
) -> Result<(), LengthMismatch> {
    if actual == expected {
        Ok(())
    } else {
        Err(LengthMismatch {
            argument,
            expected,
            actual,
        })
    }
}
