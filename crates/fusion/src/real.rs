//! The scalar types the filter runs in.

use nalgebra::RealField;

/// A floating-point scalar the filter can run in: `f32` (embedded-sized state, fastest) or
/// `f64` (the golden test's precision). Sealed: the settings are converted with
/// [`Real::of`], which only these two types implement.
pub trait Real: RealField + Copy + private::Sealed {
    /// Converts a setting or timestamp difference given in `f64`.
    fn of(value: f64) -> Self;
    /// Widens back to `f64` (for status reports).
    fn to_f64(self) -> f64;
}

impl Real for f32 {
    #[inline(always)]
    fn of(value: f64) -> Self {
        value as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

impl Real for f64 {
    #[inline(always)]
    fn of(value: f64) -> Self {
        value
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
}

mod private {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}
