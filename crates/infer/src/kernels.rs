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
//! call only to `f32` rounding, so replay runs its one-frame plan, frame by frame, on
//! every lane ([`plans_512_bit_kernels`]).
//!
//! tract fixes its instruction set at its first kernel lookup, process-wide, so the
//! choice is made once, at the first model read ([`choose_kernel_width`]); outputs differ
//! from the zmm kernels' only by `f32` rounding order, as between any two CPUs.
//!
//! tract's port probe times two short loops, so on a loaded machine two processes on the
//! same core can reach different verdicts, plan with different kernels and round
//! differently. A live run therefore records the width it planned with
//! ([`plans_512_bit_kernels`]) and a replay plans with the same one
//! ([`plan_512_bit_kernels`]) before it reads a model, so it answers bit for bit.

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

/// Set once per process, before tract first looks up a kernel.
static CHOSEN: Once = Once::new();

/// Applies [`single_port_edit`] once per process, before tract first looks up a kernel
/// (every model this crate reads calls it first), unless [`plan_512_bit_kernels`] chose
/// first. A process that used tract before, by another path, keeps the instruction set
/// tract fixed then.
pub(crate) fn choose_kernel_width() {
    CHOSEN.call_once(|| {
        if let Some(edit) = single_port_edit() {
            TRACT_CPU_ISA.set(Some(edit.to_owned()));
        }
    });
}

/// Why [`plan_512_bit_kernels`] could not give the width asked for.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{asked} asked for, {planned} planned: {why}", asked = width(*.asked), planned = width(*.planned))]
pub struct KernelWidthError {
    /// Whether 512-bit kernels were asked for.
    pub asked: bool,
    /// Whether this process plans with them.
    pub planned: bool,
    /// Why the two differ.
    pub why: &'static str,
}

fn width(zmm: bool) -> &'static str {
    if zmm {
        "tract's 512-bit f32 kernels"
    } else {
        "narrower f32 kernels"
    }
}

/// Plans this process's `f32` matrix products with tract's 512-bit kernels (`true`) or
/// without them, instead of by tract's port probe: what a replay calls, with the width
/// its recording's live run planned with, before it reads a model. An error says which
/// width the process plans with instead and why: the core has no AVX-512F, the user set
/// `TRACT_CPU_ISA`, or a model was read (and the width fixed) before.
pub fn plan_512_bit_kernels(zmm: bool) -> Result<(), KernelWidthError> {
    let (mut chosen_here, user_set) = (false, TRACT_CPU_ISA.get().is_some());
    CHOSEN.call_once(|| {
        chosen_here = true;
        // With 512-bit kernels asked for, tract's default on an AVX-512F core stands.
        if !user_set && !zmm {
            TRACT_CPU_ISA.set(Some("-avx512f".to_owned()));
        }
    });
    let planned = plans_512_bit_kernels();
    if planned == zmm {
        return Ok(());
    }
    let why = match (chosen_here, user_set) {
        (false, _) => "the width was fixed before (a model was read first)",
        (true, true) => "TRACT_CPU_ISA is set",
        (true, false) => "this core has no AVX-512F",
    };
    Err(KernelWidthError {
        asked: zmm,
        planned,
        why,
    })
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
