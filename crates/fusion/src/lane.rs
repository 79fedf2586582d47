//! The arithmetic the textbook update is written in, so that one kernel serves the scalar
//! filter and the batch (`wide::f32x8`: eight filters side by side). Every operation is the
//! same IEEE operation in every lane type, in the same order, so a batch lane computes
//! exactly what the scalar `f32` filter computes.
//!
//! The scalar `f32` filter runs the kernel in lane 0 of an `f32x4`: written on plain `f32`s,
//! LLVM's straight-line vectoriser packs the independent products into vectors and spends
//! many instructions shuffling them (the kernel took 444 instructions that way against
//! 320–373 in lane 0, counted with callgrind); lane-wise SIMD code needs no shuffles.

use std::ops::{Add, Mul, Neg, Sub};

use wide::{f32x4, f32x8};

use crate::kernel::{Stepped, textbook_marg};

/// One or more filters' worth of a scalar. Unnameable outside the crate (it is public only so
/// that [`crate::Real`] can require it); its methods carry a `lane_` prefix so they never
/// shadow nalgebra's.
pub trait Lane:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Neg<Output = Self>
{
    /// Per-lane truth value.
    type Mask: Copy;
    /// Every lane `value` (constants are written in `f64` and rounded to the lane type).
    fn lane_splat(value: f64) -> Self;
    /// `√self`, correctly rounded.
    fn lane_sqrt(self) -> Self;
    /// `1 / √self` for `self > 0`, to the type's precision.
    fn lane_inv_sqrt(self) -> Self;
    /// `self > 0` and finite: a squared norm that can be normalised by.
    fn lane_usable(self) -> Self::Mask;
    /// Per lane `if mask { if_true } else { if_false }`.
    fn lane_select(mask: Self::Mask, if_true: Self, if_false: Self) -> Self;
    /// Per lane `if mask { value } else { 0 }` (one AND in SIMD).
    fn lane_keep(mask: Self::Mask, value: Self) -> Self;
    /// Per lane `a && b`.
    fn lane_and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
}

/// One Newton step on the estimate `e ≈ 1/√x`: `e·(3 − x·e²)/2`, written as
/// `1.5·e − (½x·e)·e²` so that the three products are independent (a shorter dependency
/// chain than `e·(1.5 − ½x·e·e)`). From a 12-bit estimate it gives about 22 bits.
#[inline(always)]
fn newton_inv_sqrt<L: Lane>(x: L, estimate: L) -> L {
    L::lane_splat(1.5) * estimate - (L::lane_splat(0.5) * x * estimate) * (estimate * estimate)
}

impl Lane for f32 {
    type Mask = bool;
    #[inline(always)]
    fn lane_splat(value: f64) -> Self {
        value as f32
    }
    #[inline(always)]
    fn lane_sqrt(self) -> Self {
        self.sqrt()
    }
    #[inline(always)]
    fn lane_inv_sqrt(self) -> Self {
        inv_sqrt_f32(self)
    }
    #[inline(always)]
    fn lane_usable(self) -> bool {
        self > 0.0 && self < f32::INFINITY
    }
    #[inline(always)]
    fn lane_select(mask: bool, if_true: Self, if_false: Self) -> Self {
        if mask { if_true } else { if_false }
    }
    #[inline(always)]
    fn lane_keep(mask: bool, value: Self) -> Self {
        if mask { value } else { 0.0 }
    }
    #[inline(always)]
    fn lane_and(a: bool, b: bool) -> bool {
        a & b
    }
}

/// The hardware estimate (12 bits, `rsqrtss`) refined by one Newton step: shorter latency
/// than a square root followed by a division, and f32's own precision. `rsqrtps` returns
/// the same estimate in every lane, so [`f32x8`] matches it bit for bit.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) fn inv_sqrt_f32(x: f32) -> f32 {
    use std::arch::x86_64::{_mm_cvtss_f32, _mm_rsqrt_ss, _mm_set_ss};
    // SAFETY: SSE is part of the x86_64 baseline, so these instructions always exist.
    let estimate = unsafe { _mm_cvtss_f32(_mm_rsqrt_ss(_mm_set_ss(x))) };
    newton_inv_sqrt(x, estimate)
}

/// Elsewhere the batch's `recip_sqrt` is `1/√x` too.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
pub(crate) fn inv_sqrt_f32(x: f32) -> f32 {
    1.0 / x.sqrt()
}

impl Lane for f64 {
    type Mask = bool;
    #[inline(always)]
    fn lane_splat(value: f64) -> Self {
        value
    }
    #[inline(always)]
    fn lane_sqrt(self) -> Self {
        self.sqrt()
    }
    #[inline(always)]
    fn lane_inv_sqrt(self) -> Self {
        1.0 / self.sqrt()
    }
    #[inline(always)]
    fn lane_usable(self) -> bool {
        self > 0.0 && self < f64::INFINITY
    }
    #[inline(always)]
    fn lane_select(mask: bool, if_true: Self, if_false: Self) -> Self {
        if mask { if_true } else { if_false }
    }
    #[inline(always)]
    fn lane_keep(mask: bool, value: Self) -> Self {
        if mask { value } else { 0.0 }
    }
    #[inline(always)]
    fn lane_and(a: bool, b: bool) -> bool {
        a & b
    }
}

/// The lane-wise SIMD types: a mask is all bits set in a true lane, as `wide`'s comparisons
/// return it.
macro_rules! simd_lane {
    ($simd:ident) => {
        impl Lane for $simd {
            type Mask = $simd;
            #[inline(always)]
            fn lane_splat(value: f64) -> Self {
                $simd::splat(value as f32)
            }
            #[inline(always)]
            fn lane_sqrt(self) -> Self {
                self.sqrt()
            }
            #[inline(always)]
            fn lane_inv_sqrt(self) -> Self {
                #[cfg(target_arch = "x86_64")]
                {
                    // `rsqrtps`: per lane the estimate `rsqrtss` gives.
                    newton_inv_sqrt(self, self.recip_sqrt())
                }
                #[cfg(not(target_arch = "x86_64"))]
                {
                    $simd::ONE / self.sqrt()
                }
            }
            #[inline(always)]
            fn lane_usable(self) -> Self {
                self.simd_gt($simd::ZERO) & self.simd_lt($simd::splat(f32::INFINITY))
            }
            #[inline(always)]
            fn lane_select(mask: Self, if_true: Self, if_false: Self) -> Self {
                mask.select(if_true, if_false)
            }
            #[inline(always)]
            fn lane_keep(mask: Self, value: Self) -> Self {
                mask & value
            }
            #[inline(always)]
            fn lane_and(a: Self, b: Self) -> Self {
                a & b
            }
        }
    };
}

simd_lane!(f32x4);
simd_lane!(f32x8);

/// What the filter needs of a scalar type beyond [`Lane`].
pub trait Scalar: Lane<Mask = bool> {
    /// Whether the textbook update is faster compiled whole with AVX on a CPU without
    /// AVX-512VL (measured with the `update_loop` example: `f32` 62 → 46 ns; `f64` 76 → 84
    /// ns, so not for `f64`). With AVX-512VL both types are compiled for it.
    const AVX_UPDATE: bool;

    /// `atan2(self, x)`, the angle of the point `(x, self)`, for finite arguments: `f64`'s
    /// own, and for `f32` [`crate::real::atan2_f32`] (libm's `atan2f` took a quarter of
    /// the robust update's instructions).
    fn polar_angle(self, x: Self) -> Self;

    /// [`textbook_marg`] for one filter, with the same arguments.
    fn textbook_marg_one(
        q: [Self; 4],
        gyro: [Self; 3],
        accel: [Self; 3],
        mag: [Self; 3],
        dt: Self,
        beta: Self,
    ) -> Stepped<Self>;
}

impl Scalar for f32 {
    const AVX_UPDATE: bool = true;
    #[inline(always)]
    fn polar_angle(self, x: f32) -> f32 {
        crate::real::atan2_f32(self, x)
    }
    #[inline(always)]
    fn textbook_marg_one(
        q: [f32; 4],
        gyro: [f32; 3],
        accel: [f32; 3],
        mag: [f32; 3],
        dt: f32,
        beta: f32,
    ) -> Stepped<f32> {
        one_in_f32x4(q, gyro, accel, mag, dt, beta)
    }
}

/// One filter in lane 0 of the kernel; the other lanes compute on zeros and are dropped.
#[inline(always)]
fn one_in_f32x4(
    q: [f32; 4],
    gyro: [f32; 3],
    accel: [f32; 3],
    mag: [f32; 3],
    dt: f32,
    beta: f32,
) -> Stepped<f32> {
    let lane0 = |v: f32| f32x4::new([v, 0.0, 0.0, 0.0]);
    let stepped = textbook_marg(
        q.map(lane0),
        gyro.map(lane0),
        accel.map(lane0),
        mag.map(lane0),
        lane0(dt),
        lane0(beta),
    );
    let first = |v: f32x4| v.to_array()[0];
    Stepped {
        q: stepped.q.map(first),
        accel_used: stepped.accel_used.to_bitmask() & 1 != 0,
        mag_used: stepped.mag_used.to_bitmask() & 1 != 0,
    }
}

impl Scalar for f64 {
    const AVX_UPDATE: bool = false;
    #[inline(always)]
    fn polar_angle(self, x: f64) -> f64 {
        self.atan2(x)
    }
    #[inline(always)]
    fn textbook_marg_one(
        q: [f64; 4],
        gyro: [f64; 3],
        accel: [f64; 3],
        mag: [f64; 3],
        dt: f64,
        beta: f64,
    ) -> Stepped<f64> {
        textbook_marg(q, gyro, accel, mag, dt, beta)
    }
}

/// Eight `f32` lanes in one 256-bit AVX register. `wide::f32x8` picks its instructions when
/// the crate is compiled, which for the x86-64 baseline means two 128-bit halves; this type
/// uses the 256-bit instructions and is only ever created inside functions compiled with
/// AVX after the CPU was checked for it, where these methods inline.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) struct Avx8(std::arch::x86_64::__m256);

#[cfg(target_arch = "x86_64")]
mod avx8 {
    use std::arch::x86_64::*;
    use std::ops::{Add, Mul, Neg, Sub};

    use super::{Avx8, Lane, newton_inv_sqrt};

    // SAFETY (every `unsafe` block below): an `Avx8` exists only inside functions compiled
    // with AVX that run after `is_x86_feature_detected!("avx")`, so the instructions exist.

    impl Avx8 {
        /// Loads eight lanes.
        #[inline(always)]
        pub(crate) fn load(lanes: &[f32; 8]) -> Self {
            Avx8(unsafe { _mm256_loadu_ps(lanes.as_ptr()) })
        }
        /// The eight lanes.
        #[inline(always)]
        pub(crate) fn to_array(self) -> [f32; 8] {
            let mut lanes = [0.0; 8];
            unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), self.0) };
            lanes
        }
        /// Bit `i` set when lane `i` of a mask is true.
        #[inline(always)]
        pub(crate) fn to_bitmask(self) -> u32 {
            unsafe { _mm256_movemask_ps(self.0) as u32 }
        }
    }

    impl Add for Avx8 {
        type Output = Avx8;
        #[inline(always)]
        fn add(self, rhs: Avx8) -> Avx8 {
            Avx8(unsafe { _mm256_add_ps(self.0, rhs.0) })
        }
    }
    impl Sub for Avx8 {
        type Output = Avx8;
        #[inline(always)]
        fn sub(self, rhs: Avx8) -> Avx8 {
            Avx8(unsafe { _mm256_sub_ps(self.0, rhs.0) })
        }
    }
    impl Mul for Avx8 {
        type Output = Avx8;
        #[inline(always)]
        fn mul(self, rhs: Avx8) -> Avx8 {
            Avx8(unsafe { _mm256_mul_ps(self.0, rhs.0) })
        }
    }
    impl Neg for Avx8 {
        type Output = Avx8;
        #[inline(always)]
        fn neg(self) -> Avx8 {
            Avx8(unsafe { _mm256_xor_ps(self.0, _mm256_set1_ps(-0.0)) })
        }
    }

    impl Lane for Avx8 {
        type Mask = Avx8;
        #[inline(always)]
        fn lane_splat(value: f64) -> Self {
            Avx8(unsafe { _mm256_set1_ps(value as f32) })
        }
        #[inline(always)]
        fn lane_sqrt(self) -> Self {
            Avx8(unsafe { _mm256_sqrt_ps(self.0) })
        }
        #[inline(always)]
        fn lane_inv_sqrt(self) -> Self {
            // `vrsqrtps`: per lane the estimate `rsqrtss` gives.
            newton_inv_sqrt(self, Avx8(unsafe { _mm256_rsqrt_ps(self.0) }))
        }
        #[inline(always)]
        fn lane_usable(self) -> Self {
            unsafe {
                let positive = _mm256_cmp_ps::<_CMP_GT_OQ>(self.0, _mm256_setzero_ps());
                let finite = _mm256_cmp_ps::<_CMP_LT_OQ>(self.0, _mm256_set1_ps(f32::INFINITY));
                Avx8(_mm256_and_ps(positive, finite))
            }
        }
        #[inline(always)]
        fn lane_select(mask: Self, if_true: Self, if_false: Self) -> Self {
            Avx8(unsafe { _mm256_blendv_ps(if_false.0, if_true.0, mask.0) })
        }
        #[inline(always)]
        fn lane_keep(mask: Self, value: Self) -> Self {
            Avx8(unsafe { _mm256_and_ps(mask.0, value.0) })
        }
        #[inline(always)]
        fn lane_and(a: Self, b: Self) -> Self {
            Avx8(unsafe { _mm256_and_ps(a.0, b.0) })
        }
    }
}
