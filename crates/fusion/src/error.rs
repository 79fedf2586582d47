//! Typed errors of the filter.

use thiserror::Error;

/// A setting that cannot be used; returned by [`crate::Settings::validate`] and
/// [`crate::Filter::new`] before any sample is processed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SettingsError {
    /// A numeric setting is NaN, infinite or outside its range.
    #[error("setting `{field}` = {value} is out of range: expected {expected}")]
    OutOfRange {
        /// Dotted path of the setting, e.g. `robust.mag_rejection.dip_tolerance_rad`.
        field: &'static str,
        /// The rejected value.
        value: f64,
        /// The accepted range, in words.
        expected: &'static str,
    },
}

/// A sample the filter refused; the filter's state is unchanged when this is returned.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum UpdateError {
    /// A gyroscope component is NaN or infinite (rad/s).
    #[error("gyroscope reading [{0}, {1}, {2}] rad/s is not finite", gyro_rad_per_s[0], gyro_rad_per_s[1], gyro_rad_per_s[2])]
    NonFiniteGyro {
        /// The reading, rad/s.
        gyro_rad_per_s: [f64; 3],
    },
    /// The sample's timestamp is NaN or infinite.
    #[error("timestamp {t_s} s is not finite")]
    NonFiniteTime {
        /// The rejected timestamp, seconds.
        t_s: f64,
    },
    /// The timestamp does not advance past the previous accepted sample (dt ≤ 0).
    #[error("timestamp {t_s} s does not advance past the previous sample at {previous_t_s} s")]
    NonIncreasingTime {
        /// The rejected timestamp, seconds.
        t_s: f64,
        /// The previous accepted sample's timestamp, seconds.
        previous_t_s: f64,
    },
    /// An explicit sample period is not a positive finite number.
    #[error("sample period {dt_s} s is not positive and finite")]
    InvalidPeriod {
        /// The rejected period, seconds.
        dt_s: f64,
    },
}
