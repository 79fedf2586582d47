//! A process told which width of tract's `f32` kernels to plan with plans with it, whatever
//! tract's port probe would answer; asked once a model has fixed the width, it says so.
//! A test binary of its own: the width is chosen once per process.

use mocap_infer::{OnnxModel, OutputKind, plan_512_bit_kernels, plans_512_bit_kernels};

#[test]
fn a_width_asked_for_before_any_model_is_read_is_the_one_planned_with() {
    if std::env::var_os("TRACT_CPU_ISA").is_some() {
        eprintln!("kernel_width: skipped, TRACT_CPU_ISA is set by hand");
        return;
    }
    // Told the core has two 512-bit FMA ports, the probe would leave an AVX-512 core the
    // 512-bit kernels (the process is single-threaded here: nothing reads the variable
    // while it is set).
    unsafe { std::env::set_var("TRACT_AVX512_FMA_UNITS", "2") };
    plan_512_bit_kernels(false).expect("narrower kernels can always be planned");
    assert!(!plans_512_bit_kernels());

    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/paper_e2e.onnx");
    let spec = OnnxModel::read_metadata(path).unwrap().spec;
    let model = OnnxModel::load(path, &spec, OutputKind::Joints).unwrap();
    let kernels: Vec<String> = model
        .planned_products()
        .into_iter()
        .map(|p| p.kernel)
        .collect();
    assert!(!kernels.is_empty());
    assert!(kernels.iter().all(|k| !k.contains("avx512")), "{kernels:?}");

    // Fixed now: the other width is refused, with the reason.
    let error = plan_512_bit_kernels(true).unwrap_err();
    assert!((error.asked, error.planned) == (true, false), "{error:?}");
    assert!(error.why.contains("fixed before"), "{error}");
    assert!(error.to_string().contains("512-bit"), "{error}");
    plan_512_bit_kernels(false).expect("the width planned with is granted");
}
