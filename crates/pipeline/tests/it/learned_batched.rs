//! Batched estimates (replay and evaluation): a stateless network answers a batch of frames
//! per run, and every frame comes out exactly as one at a time — across a silent sensor's
//! fallbacks, a non-finite output and batches cut at odd places.

use crate::learned_support;

use learned_support::{fixture, repo, simulation};
use mocap_kinematics::Skeleton;
use mocap_pipeline::{Estimator, FrameOutput, Pipeline, PipelineSettings};
use mocap_sim::{Event, Fault, MotionKind};

/// Every frame of `events` through a pipeline batching `batch` frames per run over `lanes`
/// threads, and the batch the estimator granted.
fn frames(
    events: &[Event],
    estimator: Box<dyn Estimator>,
    skeleton: &Skeleton,
    batch: usize,
    lanes: usize,
) -> (Vec<FrameOutput>, usize) {
    let mut pipeline =
        Pipeline::new(PipelineSettings::default(), skeleton.clone(), estimator).unwrap();
    let granted = pipeline.batch_estimates(batch, lanes);
    let mut out = Vec::new();
    let mut last = 0;
    for event in events {
        if let Event::Datagram(d) = event {
            last = d.receive_time_ns;
            pipeline.push_datagram(&d.bytes, d.receive_time_ns, &mut out);
        }
    }
    pipeline.poll(last, &mut out);
    pipeline.flush(&mut out);
    assert_eq!(pipeline.counters().frames, out.len() as u64);
    (out, granted)
}

#[test]
fn batched_frames_are_the_frames_one_at_a_time_bit_for_bit() {
    // The left glove (node 2) goes silent mid-trial: its joints fall back while others keep
    // the network, and the batches straddle the change.
    let faults = vec![Fault::Silence {
        node: 2,
        start_s: 4.0,
        end_s: 4.7,
    }];
    let sim = simulation(MotionKind::Boxing, 3, 5.0, 77, faults);
    let skeleton = sim.skeleton().clone();
    let events: Vec<Event> = sim.collect();
    let models = [
        ("e2e", repo().join("models/e2e_default_13_loose.onnx")),
        ("hybrid", repo().join("models/hybrid_default_13_loose.onnx")),
        ("e2e", fixture("nan_wrist_e2e.onnx")),
        ("hybrid", fixture("tilt_hybrid.onnx")),
    ];
    for (kind, path) in models {
        let build = || -> Box<dyn Estimator> {
            match kind {
                "e2e" => Box::new(learned_support::load_e2e(&path, &skeleton).unwrap()),
                _ => Box::new(learned_support::load_hybrid(&path, &skeleton).unwrap()),
            }
        };
        let (single, granted) = frames(&events, build(), &skeleton, 1, 1);
        assert_eq!(granted, 1);
        let calibrated = single.iter().filter(|f| f.joints.calibrated).count();
        assert!(
            calibrated > 30,
            "{}: {calibrated} calibrated frames",
            path.display()
        );
        let joints = |keep: fn(&mocap_pipeline::JointAngle) -> bool| {
            single
                .iter()
                .flat_map(|f| &f.joints.joints)
                .filter(|j| keep(j))
                .count()
        };
        let networked = joints(|j| j.valid && !j.fallback);
        assert!(
            networked > 0,
            "{}: the network never answered",
            path.display()
        );
        let fallbacks = joints(|j| j.fallback);
        assert!(fallbacks > 0, "{}: nothing fell back", path.display());
        // (frames, lanes) asked → frames granted: alone, one run per release; with helper
        // threads, whole chunks of 8 rows (fewer when fewer are asked).
        let batchings = [
            (7, 1, 7),
            (32, 1, 32),
            (32, 2, 32),
            (7, 2, 7),
            (20, 3, 24),
            (mocap_pipeline::SHARED_REPLAY_BATCH, 2, 256),
        ];
        // With tract's 512-bit kernels (a two-port AVX-512 core) a batched plan may sum in
        // another order: the pipeline's probe then has helpers run the one-frame plan over
        // the chunks, and serves one frame at a time where it has none.
        let may_decline = mocap_infer::plans_512_bit_kernels();
        for (batch, lanes, granted_as) in batchings {
            let (batched, granted) = frames(&events, build(), &skeleton, batch, lanes);
            if may_decline && lanes == 1 && granted == 1 {
                eprintln!(
                    "{}: not batched alone on this core (512-bit kernels)",
                    path.display()
                );
            } else {
                assert_eq!(granted, granted_as, "{}", path.display());
            }
            assert_eq!(batched.len(), single.len());
            for (a, b) in single.iter().zip(&batched) {
                assert_eq!(
                    a.joints.to_json(),
                    b.joints.to_json(),
                    "{} batch {batch} × {lanes} frame {}",
                    path.display(),
                    a.joints.frame
                );
                assert_eq!(a.due_ns, b.due_ns);
                assert_eq!(a.new_calibration, b.new_calibration);
            }
        }
    }
}

#[test]
fn the_baseline_is_never_batched() {
    let sim = simulation(MotionKind::ArmSwings, 2, 1.0, 5, Vec::new());
    let skeleton = sim.skeleton().clone();
    let events: Vec<Event> = sim.collect();
    let (frames, granted) = frames(
        &events,
        learned_support::baseline(&skeleton),
        &skeleton,
        32,
        2,
    );
    assert_eq!(granted, 1);
    assert!(!frames.is_empty());
}
