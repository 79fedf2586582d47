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
    /// `1 / √self` for `self > 0`, to the type's precision.
    fn inv_sqrt(self) -> Self;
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
    #[inline(always)]
    fn inv_sqrt(self) -> Self {
        inv_sqrt_f32(self)
    }
}

/// The hardware estimate (12 bits) refined by one Newton step to about 22 bits: shorter
/// latency than a square root followed by a division, and f32's own precision.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn inv_sqrt_f32(x: f32) -> f32 {
    use std::arch::x86_64::{_mm_cvtss_f32, _mm_rsqrt_ss, _mm_set_ss};
    // SAFETY: SSE is part of the x86_64 baseline, so these instructions always exist.
    let estimate = unsafe { _mm_cvtss_f32(_mm_rsqrt_ss(_mm_set_ss(x))) };
    estimate * (1.5 - 0.5 * x * estimate * estimate)
}

#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
fn inv_sqrt_f32(x: f32) -> f32 {
    1.0 / x.sqrt()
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
    #[inline(always)]
    fn inv_sqrt(self) -> Self {
        1.0 / self.sqrt()
    }
}

mod private {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}
