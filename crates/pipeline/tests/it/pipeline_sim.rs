//! The pipeline on simulated garments, without sockets: calibration happens on the held
//! T-pose, every frame is emitted at 30 fps, and the baseline's joint angles agree with the
//! simulator's truth as well as the garment allows (tight straps: a few degrees).

use mocap_kinematics::{ErrorAccumulator, Skeleton};
use mocap_pipeline::Baseline;
use mocap_pipeline::{FrameOutput, Pipeline, PipelineSettings};
use mocap_sim::{Event, Fault, Looseness, MotionKind, Simulation, Subject, TrialSpec};
use nalgebra::UnitQuaternion;
use std::collections::HashMap;

struct Run {
    frames: Vec<FrameOutput>,
    truth: HashMap<u64, Vec<UnitQuaternion<f64>>>,
    pipeline: Pipeline,
}

/// A pipeline with the default settings and the baseline, for `sim`'s garment.
fn baseline_pipeline(sim: &Simulation) -> Pipeline {
    let skeleton = sim.skeleton().clone();
    Pipeline::new(
        PipelineSettings::default(),
        skeleton.clone(),
        Box::new(Baseline::new(skeleton)),
    )
    .unwrap()
}

fn run(kind: MotionKind, looseness: Looseness, seconds: f64) -> Run {
    let subject = Subject::generate(2, 1);
    let base = Skeleton::default_13();
    let motion = kind.build(&subject, seconds, 13, 5);
    let spec = TrialSpec::new("pipeline", subject, 5, looseness);
    let sim = Simulation::new(spec, &base, motion).unwrap();
    let mut pipeline = baseline_pipeline(&sim);
    let mut frames = Vec::new();
    let mut truth = HashMap::new();
    let mut last = 0;
    for event in sim {
        match event {
            Event::Datagram(d) => {
                last = d.receive_time_ns;
                pipeline.push_datagram(&d.bytes, d.receive_time_ns, &mut frames);
            }
            Event::Truth(t) => {
                truth.insert(t.time_ns, t.q_parent_child.clone());
            }
        }
    }
    pipeline.poll(last, &mut frames);
    Run {
        frames,
        truth,
        pipeline,
    }
}

fn errors(run: &Run) -> mocap_kinematics::ErrorReport {
    let mut acc = ErrorAccumulator::for_skeleton(run.pipeline.skeleton());
    for frame in run.frames.iter().filter(|f| f.joints.calibrated) {
        let Some(truth) = run.truth.get(&frame.joints.time_ns) else {
            continue;
        };
        let estimated: Vec<_> = frame
            .joints
            .joints
            .iter()
            .map(|j| j.q.map(|q| mocap_kinematics::from_wxyz(q).unwrap()))
            .collect();
        let truth: Vec<_> = truth.iter().copied().map(Some).collect();
        acc.add_frame(&estimated, &truth).unwrap();
    }
    acc.report()
}

#[test]
fn frames_are_continuous_and_calibration_happens_in_the_t_pose() {
    let run = run(MotionKind::ArmSwings, Looseness::Loose, 8.0);
    let numbers: Vec<u64> = run.frames.iter().map(|f| f.joints.frame).collect();
    assert!(
        numbers.windows(2).all(|w| w[1] == w[0] + 1),
        "frames are consecutive"
    );
    // 11 s of data at 30 fps, minus the jitter delay at the end.
    assert!(
        (320..=332).contains(&numbers.len()),
        "{} frames",
        numbers.len()
    );
    let calibrated_at = run
        .frames
        .iter()
        .position(|f| f.new_calibration.is_some())
        .unwrap_or_else(|| {
            panic!(
                "not calibrated: {:?} {:?}",
                run.pipeline.calibration_search(),
                run.pipeline.counters().calibration_windows_rejected
            )
        });
    let t = calibrated_at as f64 / 30.0;
    assert!(
        (1.5..3.0).contains(&t),
        "calibrated {t:.2} s into the 3 s T-pose"
    );
    assert_eq!(run.pipeline.counters().calibrations, 1);
    assert!(
        run.frames[calibrated_at..]
            .iter()
            .all(|f| f.joints.joints.iter().all(|j| j.valid))
    );
}

#[test]
fn baseline_is_accurate_on_tight_straps() {
    let run = run(MotionKind::UpperArmLifts, Looseness::Tight, 20.0);
    let report = errors(&run);
    let rmse = report.overall.euler_rmse_deg.unwrap();
    assert!(rmse < 6.0, "tight baseline RMSE {rmse:.2}°");
    assert!(report.overall.geodesic_mean_deg.unwrap() < 5.0);
}

#[test]
fn baseline_degrades_on_a_loose_garment() {
    let tight = errors(&run(MotionKind::Boxing, Looseness::Tight, 20.0))
        .overall
        .euler_rmse_deg
        .unwrap();
    let loose = errors(&run(MotionKind::Boxing, Looseness::Loose, 20.0))
        .overall
        .euler_rmse_deg
        .unwrap();
    assert!(
        loose > 2.0 * tight,
        "loose {loose:.2}° vs tight {tight:.2}°"
    );
}

/// Every node of the garment silent from 5 s to 9 s of the trial, polled as a live frame
/// loop would (`poll_every_ns`) or only when datagrams arrive.
fn silent_garment(poll_every_ns: Option<u64>) -> (Vec<FrameOutput>, Pipeline) {
    let subject = Subject::generate(2, 1);
    let motion = MotionKind::ArmSwings.build(&subject, 8.0, 13, 5);
    let mut spec = TrialSpec::new("idle", subject, 5, Looseness::Loose);
    spec.faults = (0..16)
        .map(|node| Fault::Silence {
            node,
            start_s: 5.0,
            end_s: 9.0,
        })
        .collect();
    let sim = Simulation::new(spec, &Skeleton::default_13(), motion).unwrap();
    let mut pipeline = baseline_pipeline(&sim);
    let mut frames = Vec::new();
    let mut polled = None;
    for event in sim {
        let Event::Datagram(d) = event else { continue };
        if let Some(step) = poll_every_ns {
            let polled = polled.get_or_insert(d.receive_time_ns);
            while *polled + step < d.receive_time_ns {
                *polled += step;
                pipeline.poll(*polled, &mut frames);
            }
        }
        pipeline.push_datagram(&d.bytes, d.receive_time_ns, &mut frames);
    }
    (frames, pipeline)
}

#[test]
fn a_silent_garment_pauses_its_frames_and_resumes_at_its_next_reading() {
    let (frames, pipeline) = silent_garment(None);
    let numbers: Vec<u64> = frames.iter().map(|f| f.joints.frame).collect();
    let gaps: Vec<(u64, u64)> = numbers
        .windows(2)
        .filter(|w| w[1] != w[0] + 1)
        .map(|w| (w[0], w[1]))
        .collect();
    assert_eq!(gaps.len(), 1, "one pause: {gaps:?}");
    let (last_before, first_after) = gaps[0];
    let start = frames[0].joints.time_ns as f64 * 1e-9;
    let at = |frame: u64| frame as f64 / 30.0 - start;
    // Silent from 5 s: 250 ms of sensor timeout and 2 s of frames with every IMU missing.
    assert!(
        (7.1..7.4).contains(&at(last_before)),
        "last frame {:.3} s",
        at(last_before)
    );
    assert!(
        (8.9..9.1).contains(&at(first_after)),
        "resumed {:.3} s",
        at(first_after)
    );
    let before = frames
        .iter()
        .find(|f| f.joints.frame == last_before)
        .unwrap();
    assert!(before.sensors.iter().all(Option::is_none));
    let counters = pipeline.counters();
    assert_eq!(counters.idle_pauses, 1);
    assert_eq!(counters.frames_skipped_idle, first_after - last_before - 1);
    assert_eq!(counters.frames, numbers.len() as u64);
    // The frames after the pause are as good as before it: every joint valid again.
    let resumed = frames
        .iter()
        .position(|f| f.joints.frame == first_after)
        .unwrap();
    assert!(
        frames[resumed + 10..]
            .iter()
            .all(|f| f.joints.joints.iter().all(|j| j.valid))
    );
}

#[test]
fn the_pause_is_the_same_whenever_the_caller_polls() {
    let key = |frames: &[FrameOutput]| -> Vec<String> {
        frames
            .iter()
            .map(|f| serde_json::to_string(&f.joints).unwrap())
            .collect()
    };
    let (on_datagrams, _) = silent_garment(None);
    let (every_5_ms, pipeline) = silent_garment(Some(5_000_000));
    assert!(
        pipeline.next_frame().is_some(),
        "streaming again at the end"
    );
    assert_eq!(key(&on_datagrams), key(&every_5_ms));
}
