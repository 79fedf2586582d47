//! Which width of tract's `f32` matrix kernels a process plans with.
//!
//! On an AVX-512 core tract picks its 512-bit (zmm) `f32` kernels. Where the core has one
//! 512-bit FMA port (AMD Zen 4, Intel's AVX-512 client parts), a zmm FMA retires at the
//! rate of two 256-bit ones, so the wider tile gains no throughput, and its larger tiles
//! and packing cost more at this project's shapes (12–13 rows per frame). On a 2-core
//! AMD EPYC (Zen 4) the 256-bit kernels ran the shipped end-to-end network 11 % faster
//! one frame per call and 13 % faster 16 and 64 frames per call (README). There the
//! batched plans also answer bit for bit as one frame per call only with the 256-bit
//! kernels, so only with them does replay batch the end-to-end network. tract already
//! prefers its 256-bit int8 kernel on such cores, from its own port probe; this applies
//! the same probe to the `f32` kernels by taking AVX-512F out of tract's instruction set
//! (`TRACT_CPU_ISA=-avx512f`, which a user can also set, or override, by hand).
//!
//! On a core with two 512-bit FMA ports (an AMD EPYC of family 26, Zen 5) the zmm kernels
//! stay; there the shipped end-to-end network's batched plans agree with one frame per
//! call only to `f32` rounding, so replay serves it one frame at a time
//! ([`plans_512_bit_kernels`]).
//!
//! tract fixes its instruction set at its first kernel lookup, process-wide, so the
//! choice is made once, at the first model read ([`choose_kernel_width`]); outputs differ
//! from the zmm kernels' only by `f32` rounding order, as between any two CPUs.

use std::sync::Once;

use tract_onnx::tract_core::tract_linalg::knobs::TRACT_CPU_ISA;

/// The edit of tract's instruction set this process applies, if any: `-avx512f` on an
/// AVX-512 VNNI core with one 512-bit FMA port (tract's probe, which needs VNNI; on an
/// older AVX-512 core it cannot tell one port from two, and the zmm kernels stay).
/// None where the user set `TRACT_CPU_ISA` (by environment or in code) themselves.
pub(crate) fn single_port_edit() -> Option<&'static str> {
    if TRACT_CPU_ISA.get().is_some() {
        return None;
    }
    single_avx512_fma_port().then_some("-avx512f")
}

/// Whether tract's probe finds one 512-bit FMA port on an AVX-512 VNNI core.
#[cfg(target_arch = "x86_64")]
fn single_avx512_fma_port() -> bool {
    use tract_onnx::tract_core::tract_linalg::x86_64::fma_width::avx512_fma_units;
    std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx512vnni")
        && avx512_fma_units() == 1
}

#[cfg(not(target_arch = "x86_64"))]
fn single_avx512_fma_port() -> bool {
    false
}

/// Applies [`single_port_edit`] once per process, before tract first looks up a kernel
/// (every model this crate reads calls it first). A process that used tract before, by
/// another path, keeps the instruction set tract fixed then.
pub(crate) fn choose_kernel_width() {
    static CHOSEN: Once = Once::new();
    CHOSEN.call_once(|| {
        if let Some(edit) = single_port_edit() {
            TRACT_CPU_ISA.set(Some(edit.to_owned()));
        }
    });
}

/// Whether tract plans this process's `f32` matrix products with its 512-bit kernels: on an
/// AVX-512F core that neither this crate (a one-port core) nor the user
/// (`TRACT_CPU_ISA=-avx512f`) took them from. With them a batched plan may sum in another
/// order than one frame per run (the shipped end-to-end network's do), and replay's
/// bit-for-bit probe then serves that model one frame at a time (`mocap_pipeline`).
pub fn plans_512_bit_kernels() -> bool {
    choose_kernel_width();
    #[cfg(target_arch = "x86_64")]
    {
        use tract_onnx::tract_core::tract_linalg::isa::{Isa, native};
        native().has(Isa::X86_64Avx512f)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
