//! The learned estimators on simulated trials with fixture models of known output
//! (tests/fixtures/make_learned_fixtures.py), against independent references: Eq. 2
//! computed here with the displacements the model implies.

mod learned_support;

use learned_support::{angle_deg, eq2, estimates, fixture, run, simulation};
use mocap_server::estimator::{EndToEnd, Hybrid};
use mocap_sim::MotionKind;
use nalgebra::UnitQuaternion;

#[test]
fn a_hybrid_predicting_zero_displacement_is_eq2_with_the_nominal_mounts() {
    let sim = simulation(MotionKind::ArmSwings, 3, 4.0, 21, Vec::new());
    let run = run(sim, |s| {
        Box::new(Hybrid::load(fixture("zero_hybrid.onnx"), s).unwrap())
    });
    let nominal = run.skeleton.nominal_displacements();
    let head = run.skeleton.imu_range(run.skeleton.root());
    let calibrated = run.calibrated();
    assert!(
        calibrated.len() > 100,
        "{} calibrated frames",
        calibrated.len()
    );
    let mut largest_from_baseline: f64 = 0.0;
    for (frame, calibration) in &calibrated {
        assert_eq!(frame.joints.estimator, "hybrid");
        // Zero deltas: every sensor at its nominal mount, except the head's, which keeps
        // its calibration value (the root of Eq. 3's labels).
        let mut mounts = nominal.clone();
        mounts[head.clone()].copy_from_slice(&calibration.q_segment_sensor[head.clone()]);
        let reference = eq2(&run.skeleton, frame, &mounts);
        let baseline = eq2(&run.skeleton, frame, &calibration.q_segment_sensor);
        for ((joint, expected), baseline) in
            frame.joints.joints.iter().zip(&reference).zip(&baseline)
        {
            assert!(
                !joint.fallback,
                "frame {} {}",
                frame.joints.frame, joint.name
            );
            let got = joint.q.map(|q| mocap_kinematics::from_wxyz(q).unwrap());
            assert!(
                angle_deg(got, *expected) < 1e-6,
                "frame {} {}",
                frame.joints.frame,
                joint.name
            );
            largest_from_baseline = largest_from_baseline.max(angle_deg(got, *baseline));
        }
    }
    // The loose garment's calibration values are far from the nominal mounts, so this is
    // not the baseline in disguise.
    assert!(largest_from_baseline > 5.0, "{largest_from_baseline:.2}°");
}

#[test]
fn an_end_to_end_model_predicting_zero_gives_identity_joints() {
    let sim = simulation(MotionKind::Boxing, 4, 3.0, 22, Vec::new());
    let run = run(sim, |s| {
        Box::new(EndToEnd::load(fixture("zero_e2e.onnx"), s).unwrap())
    });
    let calibrated = run.calibrated();
    assert!(calibrated.len() > 60);
    for (frame, _) in &calibrated {
        assert_eq!(frame.joints.estimator, "e2e");
        for (joint, q) in frame.joints.joints.iter().zip(estimates(frame)) {
            assert!(!joint.fallback);
            assert!(
                angle_deg(q, Some(UnitQuaternion::identity())) < 1e-9,
                "{}",
                joint.name
            );
        }
    }
    // Before calibration nothing is estimated, by any estimator.
    let first = run.frames.iter().position(|f| f.joints.calibrated).unwrap();
    assert!(first > 0);
    assert!(
        run.frames[..first]
            .iter()
            .all(|f| f.joints.joints.iter().all(|j| j.q.is_none()))
    );
}

#[test]
fn a_non_finite_output_falls_back_to_the_baseline_for_its_joint_only() {
    let sim = simulation(MotionKind::UpperArmLifts, 5, 3.0, 23, Vec::new());
    let run = run(sim, |s| {
        Box::new(EndToEnd::load(fixture("nan_wrist_e2e.onnx"), s).unwrap())
    });
    let wrist = run.skeleton.joint_index("left_wrist").unwrap();
    for (frame, calibration) in run.calibrated() {
        let baseline = eq2(&run.skeleton, frame, &calibration.q_segment_sensor);
        for (index, (joint, q)) in frame.joints.joints.iter().zip(estimates(frame)).enumerate() {
            assert!(joint.q.unwrap().iter().all(|v| v.is_finite()));
            if index == wrist {
                assert!(joint.fallback && joint.valid);
                assert!(angle_deg(q, baseline[index]) < 1e-9);
            } else {
                assert!(!joint.fallback);
                assert!(angle_deg(q, Some(UnitQuaternion::identity())) < 1e-9);
            }
        }
    }
}
