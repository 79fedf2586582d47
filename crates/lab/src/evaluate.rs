//! Accuracy against ground truth, the core of `mocapd eval`: recordings that carry truth
//! are replayed through the pipeline, every calibrated frame is paired with the truth at
//! its time, and the errors go into `mocap_kinematics::ErrorAccumulator` — the one place
//! the paper's measures are computed: Euler MAE (its Eq. 4 measure) and RMSE (its Table I),
//! each angle difference wrapped, and the mean geodesic angle, per joint and pooled.
//!
//! [`replay_with_truth`] is also what `mocapd dataset` replays trials with, so both see the
//! same frames paired with the same truth.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};

use mocap_kinematics::{
    ErrorAccumulator, ErrorReport, ErrorSummary, MetricsError, Skeleton, from_wxyz,
};
use mocap_sim::TruthFrame;
use nalgebra::UnitQuaternion;
use serde_json::{Value, json};

use mocap_pipeline::JointFrame;
use mocap_pipeline::{FrameOutput, Pipeline, REPLAY_BATCH};

/// The ground truth of one frame that evaluation and dataset labels need: the joint
/// rotations `q_parent_child` (joint order) at hub time `time_ns`.
#[derive(Debug, Clone, PartialEq)]
pub struct JointTruth {
    /// Hub time, ns (the pipeline's frame time it belongs to).
    pub time_ns: u64,
    /// `q_parent_child` per joint.
    pub q_parent_child: Vec<UnitQuaternion<f64>>,
}

impl From<&TruthFrame> for JointTruth {
    fn from(frame: &TruthFrame) -> Self {
        Self {
            time_ns: frame.time_ns,
            q_parent_child: frame.q_parent_child.clone(),
        }
    }
}

/// One event of a recording with truth, in any order (hub receive order is cheapest).
#[derive(Debug, Clone, PartialEq)]
pub enum TrialEvent {
    /// A datagram as the hub received it (`/garment/datagram`).
    Datagram {
        /// Hub receive time, ns.
        receive_ns: u64,
        /// The bytes as received.
        bytes: Vec<u8>,
    },
    /// Ground truth of one frame (`/truth/joints`).
    Truth(JointTruth),
}

impl From<mocap_sim::Event> for TrialEvent {
    fn from(event: mocap_sim::Event) -> Self {
        match event {
            mocap_sim::Event::Datagram(d) => Self::Datagram {
                receive_ns: d.receive_time_ns,
                bytes: d.bytes,
            },
            mocap_sim::Event::Truth(t) => Self::Truth(JointTruth::from(&*t)),
        }
    }
}

/// How a replay ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplayEnd {
    /// Every event was consumed and the remaining frames flushed.
    Complete,
    /// The stop flag was raised; frames not yet handed out are dropped.
    Stopped,
}

/// Feeds `events` through `pipeline` and hands every frame to `on_frame` in frame order,
/// with the truth at its time if the recording has one. Truth and datagrams may come in
/// any order: a frame waits until truth at its time arrives or the truth stream has passed
/// it; with events in hub-time order (truth at `t`, the frame due at `t` + jitter delay)
/// at most a few frames wait. At the end the pipeline is polled at the last receive time,
/// as replay does. `stop` is checked before every event.
pub fn replay_with_truth<E>(
    pipeline: &mut Pipeline,
    events: impl IntoIterator<Item = Result<TrialEvent, E>>,
    stop: &AtomicBool,
    mut on_frame: impl FnMut(FrameOutput, Option<JointTruth>),
) -> Result<ReplayEnd, E> {
    let mut truth: BTreeMap<u64, JointTruth> = BTreeMap::new();
    let mut latest_truth: Option<u64> = None;
    let mut pending: VecDeque<FrameOutput> = VecDeque::new();
    let mut emitted = Vec::new();
    let mut last_receive = None;
    // A stateless network answers a batch of frames per run, each as it would alone; one
    // lane, as the evaluation already replays one trial per core.
    pipeline.batch_estimates(REPLAY_BATCH, 1);
    let mut release = |pending: &mut VecDeque<FrameOutput>,
                       truth: &mut BTreeMap<u64, JointTruth>,
                       latest_truth: Option<u64>,
                       flush: bool| {
        while let Some(frame) = pending.front() {
            let t = frame.joints.time_ns;
            let matched = truth.remove(&t);
            if matched.is_none() && !flush && latest_truth.is_none_or(|latest| latest < t) {
                break;
            }
            let frame = pending.pop_front().expect("front exists");
            // Truth older than this frame can no longer match one.
            while truth.first_key_value().is_some_and(|(&k, _)| k < t) {
                truth.pop_first();
            }
            on_frame(frame, matched);
        }
    };
    for event in events {
        if stop.load(Ordering::Relaxed) {
            return Ok(ReplayEnd::Stopped);
        }
        match event? {
            TrialEvent::Datagram { receive_ns, bytes } => {
                last_receive = Some(receive_ns);
                pipeline.push_datagram(&bytes, receive_ns, &mut emitted);
                pending.extend(emitted.drain(..));
            }
            TrialEvent::Truth(frame) => {
                latest_truth = latest_truth.max(Some(frame.time_ns));
                truth.insert(frame.time_ns, frame);
            }
        }
        release(&mut pending, &mut truth, latest_truth, false);
    }
    if let Some(last) = last_receive {
        pipeline.poll(last, &mut emitted);
    }
    pipeline.flush(&mut emitted);
    pending.extend(emitted.drain(..));
    release(&mut pending, &mut truth, latest_truth, true);
    Ok(ReplayEnd::Complete)
}

/// Why frames could not be scored.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A frame names other joints (or another order) than the evaluation's skeleton.
    #[error("frame {frame} has joints {found:?}, the evaluation scores {expected:?}")]
    Joints {
        /// Frame number.
        frame: u64,
        /// The frame's joint names.
        found: Vec<String>,
        /// The evaluation's joint names.
        expected: Vec<String>,
    },
    /// A joint quaternion in a frame is not a unit quaternion.
    #[error("frame {frame}, joint {joint}: {reason}")]
    Quaternion {
        /// Frame number.
        frame: u64,
        /// Joint name.
        joint: String,
        /// Why it was refused.
        reason: String,
    },
    /// Two evaluations over different joints cannot be pooled, or a truth frame has the
    /// wrong number of joints.
    #[error(transparent)]
    Metrics(#[from] MetricsError),
}

/// How the frames of the recordings were used.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameCounts {
    /// Calibrated frames paired with truth: scored.
    pub scored: u64,
    /// Frames before the first calibration (every joint invalid): not scored.
    pub uncalibrated: u64,
    /// Calibrated frames without truth at their time: not scored.
    pub without_truth: u64,
}

/// Pooled errors of one or more recordings, per joint and overall.
///
/// A scored frame's joints count where the estimate is valid; an invalid joint (a sensor
/// it needs missing) is counted per joint, not scored. Joints an estimator answered by
/// falling back to the baseline are scored and counted.
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    errors: ErrorAccumulator,
    fallback: Vec<u64>,
    frames: FrameCounts,
    recordings: u64,
    estimators: BTreeSet<String>,
    estimated: Vec<Option<UnitQuaternion<f64>>>,
    truth: Vec<Option<UnitQuaternion<f64>>>,
}

impl Evaluation {
    /// An empty evaluation over `skeleton`'s joints.
    pub fn for_skeleton(skeleton: &Skeleton) -> Self {
        Self::new(skeleton.joint_names())
    }

    /// An empty evaluation over these joints, in frame order.
    pub fn new(joint_names: impl IntoIterator<Item = impl Into<String>>) -> Self {
        let errors = ErrorAccumulator::new(joint_names);
        let joints = errors.joint_names().len();
        Self {
            errors,
            fallback: vec![0; joints],
            frames: FrameCounts::default(),
            recordings: 0,
            estimators: BTreeSet::new(),
            estimated: vec![None; joints],
            truth: vec![None; joints],
        }
    }

    /// Scores one frame against `truth` (`None`: the recording has no truth at its time).
    /// Frames before calibration are counted, not scored.
    pub fn add_frame(
        &mut self,
        frame: &JointFrame,
        truth: Option<&JointTruth>,
    ) -> Result<(), EvalError> {
        let names = self.errors.joint_names();
        if frame.joints.len() != names.len()
            || frame.joints.iter().zip(names).any(|(j, n)| j.name != *n)
        {
            return Err(EvalError::Joints {
                frame: frame.frame,
                found: frame.joints.iter().map(|j| j.name.clone()).collect(),
                expected: names.to_vec(),
            });
        }
        self.estimators.insert(frame.estimator.clone());
        if !frame.calibrated {
            self.frames.uncalibrated += 1;
            return Ok(());
        }
        let Some(truth) = truth else {
            self.frames.without_truth += 1;
            return Ok(());
        };
        for (slot, joint) in self.estimated.iter_mut().zip(&frame.joints) {
            *slot = match joint.q {
                Some(wxyz) => Some(from_wxyz(wxyz).map_err(|e| EvalError::Quaternion {
                    frame: frame.frame,
                    joint: joint.name.clone(),
                    reason: e.to_string(),
                })?),
                None => None,
            };
        }
        self.truth.clear();
        self.truth
            .extend(truth.q_parent_child.iter().copied().map(Some));
        self.errors.add_frame(&self.estimated, &self.truth)?;
        for (count, joint) in self.fallback.iter_mut().zip(&frame.joints) {
            *count += u64::from(joint.fallback);
        }
        self.frames.scored += 1;
        Ok(())
    }

    /// Marks the end of one recording (for the count in the report).
    pub fn finish_recording(&mut self) {
        self.recordings += 1;
    }

    /// Pools another evaluation over the same joints into this one.
    pub fn merge(&mut self, other: &Evaluation) -> Result<(), EvalError> {
        self.errors.merge(&other.errors)?;
        for (mine, theirs) in self.fallback.iter_mut().zip(&other.fallback) {
            *mine += theirs;
        }
        self.frames.scored += other.frames.scored;
        self.frames.uncalibrated += other.frames.uncalibrated;
        self.frames.without_truth += other.frames.without_truth;
        self.recordings += other.recordings;
        self.estimators.extend(other.estimators.iter().cloned());
        Ok(())
    }

    /// The figures so far.
    pub fn report(&self) -> EvalReport {
        EvalReport {
            estimators: self.estimators.iter().cloned().collect(),
            recordings: self.recordings,
            frames: self.frames,
            errors: self.errors.report(),
            fallback: self.fallback.clone(),
        }
    }
}

/// Replays one recording through `pipeline` ([`replay_with_truth`]) and scores its frames
/// into `evaluation`.
pub fn evaluate_recording<E: From<EvalError>>(
    pipeline: &mut Pipeline,
    events: impl IntoIterator<Item = Result<TrialEvent, E>>,
    evaluation: &mut Evaluation,
) -> Result<(), E> {
    let mut failure = None;
    let never = AtomicBool::new(false);
    replay_with_truth(pipeline, events, &never, |frame, truth| {
        if failure.is_none()
            && let Err(e) = evaluation.add_frame(&frame.joints, truth.as_ref())
        {
            failure = Some(e);
        }
    })?;
    if let Some(e) = failure {
        return Err(e.into());
    }
    evaluation.finish_recording();
    Ok(())
}

/// What `mocapd eval` prints and saves.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalReport {
    /// Estimators whose frames were scored (normally one).
    pub estimators: Vec<String>,
    /// Recordings pooled.
    pub recordings: u64,
    /// How the frames were used.
    pub frames: FrameCounts,
    /// Per-joint and pooled errors, degrees.
    pub errors: ErrorReport,
    /// Per joint: scored frames answered by a fallback to the baseline.
    pub fallback: Vec<u64>,
}

impl EvalReport {
    /// The report as JSON: the pooled figures under `overall.rmse_deg`, `overall.mae_deg`
    /// and `overall.geodesic_deg` (degrees, `null` without a valid sample), per-axis
    /// figures under `overall.axis_rmse_deg.{z,y,x}` and `overall.axis_mae_deg.{z,y,x}`,
    /// the same per joint under `joints[]`, and the frame counts.
    pub fn to_json(&self) -> Value {
        let total_fallback = self.fallback.iter().sum();
        let joints: Vec<Value> = self
            .errors
            .joints
            .iter()
            .zip(&self.fallback)
            .map(|(joint, &fallback)| {
                let mut entry = summary_json(&joint.errors, fallback);
                entry["name"] = Value::String(joint.joint.clone());
                entry
            })
            .collect();
        json!({
            "estimators": self.estimators,
            "recordings": self.recordings,
            "frames": {
                "scored": self.frames.scored,
                "uncalibrated": self.frames.uncalibrated,
                "without_truth": self.frames.without_truth,
            },
            "overall": summary_json(&self.errors.overall, total_fallback),
            "joints": joints,
        })
    }

    /// The report as a text table: per joint RMSE, MAE and mean geodesic error (degrees),
    /// joint-frames scored, invalid and answered by fallback; then the pooled row and the
    /// frame counts.
    pub fn to_table(&self) -> String {
        let width = self
            .errors
            .joints
            .iter()
            .map(|j| j.joint.len())
            .chain([7])
            .max()
            .unwrap_or(7);
        let mut out = format!(
            "{:<width$}  {:>8}  {:>8}  {:>10}  {:>8}  {:>7}  {:>8}\n",
            "joint", "RMSE °", "MAE °", "geodesic °", "scored", "invalid", "fallback"
        );
        let row = |name: &str, s: &ErrorSummary, fallback: u64| {
            let deg = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.2}"));
            format!(
                "{name:<width$}  {:>8}  {:>8}  {:>10}  {:>8}  {:>7}  {:>8}\n",
                deg(s.euler_rmse_deg),
                deg(s.euler_mae_deg),
                deg(s.geodesic_mean_deg),
                s.valid,
                s.invalid,
                fallback
            )
        };
        for (joint, &fallback) in self.errors.joints.iter().zip(&self.fallback) {
            out += &row(&joint.joint, &joint.errors, fallback);
        }
        out += &"-".repeat(width + 61);
        out.push('\n');
        out += &row("overall", &self.errors.overall, self.fallback.iter().sum());
        let estimators = if self.estimators.is_empty() {
            "none".to_string()
        } else {
            self.estimators.join(", ")
        };
        out += &format!(
            "frames: {} scored, {} before calibration, {} without truth; {} recording(s); estimator {}\n",
            self.frames.scored,
            self.frames.uncalibrated,
            self.frames.without_truth,
            self.recordings,
            estimators
        );
        out
    }
}

fn summary_json(summary: &ErrorSummary, fallback: u64) -> Value {
    let axes = |v: Option<[f64; 3]>| v.map(|[z, y, x]| json!({ "z": z, "y": y, "x": x }));
    json!({
        "rmse_deg": summary.euler_rmse_deg,
        "mae_deg": summary.euler_mae_deg,
        "geodesic_deg": summary.geodesic_mean_deg,
        "axis_rmse_deg": axes(summary.euler_axis_rmse_deg),
        "axis_mae_deg": axes(summary.euler_axis_mae_deg),
        "scored": summary.valid,
        "invalid": summary.invalid,
        "fallback": fallback,
    })
}
