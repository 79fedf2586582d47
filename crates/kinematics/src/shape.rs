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

/// What a slice argument has one entry for.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Per {
    Segment,
    Joint,
    Imu,
}

/// `Ok` when a slice has one entry per segment, joint or IMU of the skeleton.
pub(crate) fn check_per(
    skeleton: &crate::Skeleton,
    per: Per,
    argument: &'static str,
    actual: usize,
) -> Result<(), LengthMismatch> {
    let expected = match per {
        Per::Segment => skeleton.segment_count(),
        Per::Joint => skeleton.joint_count(),
        Per::Imu => skeleton.imu_count(),
    };
    check_len(argument, expected, actual)
}
