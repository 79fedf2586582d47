//! The Foxglove live output (`[output.foxglove] listen`, `--foxglove ADDR`): a Foxglove
//! WebSocket server (Foxglove's own SDK, the `foxglove` crate) that the Foxglove app opens
//! as a live source (docs/output.md, "Foxglove live").
//!
//! It publishes the recording's topics with the recording's bytes and schemas — `/pose/joints`
//! (`mocapd.JointFrame`), `/tf` (`foxglove.FrameTransforms`) and `/diagnostics`
//! (`mocapd.Diagnostics`), all JSON — so what a Foxglove user sees live is what the MCAP file
//! holds, plus [`SKELETON_TOPIC`], a `foxglove.SceneUpdate` (protobuf) drawing the estimated
//! skeleton: bones as lines, joints as spheres, a joint that is not valid or that fell back
//! to the baseline in [`INVALID_COLOR`].
//!
//! The server runs on a tokio runtime of its own (one worker thread) created by the sink, so
//! the service's runtime and the frame loop share nothing with it. Logging a message only
//! queues it for each subscribed client (the SDK's per-client backlog, [`CLIENT_BACKLOG`]
//! messages, drops the oldest when a client is slow), so a slow or vanished client never
//! holds up the output's worker, let alone the frame loop.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use foxglove::messages::{
    Color, Duration as FoxgloveDuration, KeyValuePair, LinePrimitive, Point3, Pose, Quaternion,
    SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3, line_primitive,
};
use foxglove::{Channel, ChannelBuilder, Context, PartialMetadata, RawChannel, WebSocketServer};
use mocap_kinematics::{SegmentPose, Skeleton};
use mocap_recording::frame_records::tf_message;
use mocap_recording::{Topic, topic};

use crate::sink::{DiagnosticsMessage, OutputFrame, Sink};

/// The topic of the skeleton drawing.
pub const SKELETON_TOPIC: &str = "/pose/skeleton";
/// Messages each client may have waiting before the oldest are dropped (about 8 s of
/// frames on all four topics).
pub const CLIENT_BACKLOG: usize = 1024;
/// The colour of the bones: light grey.
pub const BONE_COLOR: [f64; 4] = [0.85, 0.85, 0.85, 1.0];
/// The colour of a valid joint: green.
pub const VALID_COLOR: [f64; 4] = [0.2, 0.8, 0.3, 1.0];
/// The colour of a joint that is not valid or fell back to the baseline: red.
pub const INVALID_COLOR: [f64; 4] = [0.95, 0.25, 0.2, 1.0];
/// Diameter of a joint's sphere, m.
pub const JOINT_DIAMETER_M: f64 = 0.05;
/// Thickness of the bone lines, m.
pub const BONE_THICKNESS_M: f64 = 0.02;
/// How long a graceful stop may wait for the clients' connections to close.
const STOP_TIMEOUT: Duration = Duration::from_secs(2);

/// The Foxglove live output.
pub struct FoxgloveSink {
    runtime: Option<tokio::runtime::Runtime>,
    server: Option<foxglove::WebSocketServerHandle>,
    addr: SocketAddr,
    /// The channels' context: they close when it is dropped.
    _context: Arc<Context>,
    joints: Arc<RawChannel>,
    tf: Arc<RawChannel>,
    diagnostics: Arc<RawChannel>,
    skeleton: Channel<SceneUpdate>,
    /// Per garment, the last skeleton drawn: held while a joint or the head is missing.
    last_pose: BTreeMap<u16, Vec<SegmentPose>>,
}

impl FoxgloveSink {
    /// Start a server listening on `listen`.
    pub fn start(listen: SocketAddr) -> Result<Self, String> {
        let context = Context::new();
        let raw = |topic: &Topic| {
            let schema = topic
                .schema
                .map(|s| foxglove::Schema::new(s.name, s.encoding, s.text.as_bytes()));
            ChannelBuilder::new(topic.name)
                .context(&context)
                .message_encoding(topic.message_encoding)
                .schema(schema)
                .add_metadata("description", topic.description)
                .build_raw()
                .map_err(|e| format!("Foxglove channel {}: {e}", topic.name))
        };
        let (joints, tf, diagnostics) = (
            raw(&topic::POSE_JOINTS)?,
            raw(&topic::TF)?,
            raw(&topic::DIAGNOSTICS)?,
        );
        let skeleton = ChannelBuilder::new(SKELETON_TOPIC)
            .context(&context)
            .add_metadata(
                "description",
                "the estimated skeleton: bones as lines, joints as spheres (red: not valid or fallback)",
            )
            .build::<SceneUpdate>();
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("foxglove")
            .enable_all()
            .build()
            .map_err(|e| format!("cannot start the Foxglove server's runtime: {e}"))?;
        let server = WebSocketServer::new()
            .name(format!("mocapd {}", env!("CARGO_PKG_VERSION")))
            .bind(listen.ip().to_string(), listen.port())
            .context(&context)
            .message_backlog_size(CLIENT_BACKLOG)
            .tokio_runtime(runtime.handle());
        // From here on a failure drops the sink, whose `Drop` stops the runtime in a way
        // allowed on the caller's (async) thread.
        let mut sink = Self {
            runtime: Some(runtime),
            server: None,
            addr: listen,
            _context: context,
            joints,
            tf,
            diagnostics,
            skeleton,
            last_pose: BTreeMap::new(),
        };
        let runtime = sink.runtime.as_ref().expect("just set");
        // Started from a thread of its own: the caller may be on the service's runtime,
        // where blocking on another one is refused.
        let started = std::thread::scope(|scope| {
            scope
                .spawn(|| runtime.block_on(server.start()))
                .join()
                .map_err(|_| "the Foxglove server panicked while starting".to_owned())
        })?;
        let server = started.map_err(|e| format!("cannot serve Foxglove on {listen}: {e}"))?;
        sink.addr = SocketAddr::new(listen.ip(), server.port());
        sink.server = Some(server);
        let addr = sink.addr;
        tracing::info!(%addr, "Foxglove WebSocket server (open ws://{addr} in the Foxglove app)");
        Ok(sink)
    }

    /// The address it listens on.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }
}

impl Sink for FoxgloveSink {
    fn name(&self) -> &'static str {
        "foxglove"
    }

    fn send(&mut self, frame: &OutputFrame) -> Result<(), String> {
        let time_ns = frame.joints.time_ns;
        let at = PartialMetadata::with_log_time(time_ns);
        if self.joints.has_sinks() {
            self.joints
                .log_with_meta(frame.joints.to_json().as_bytes(), at);
        }
        let garment = frame.joints.garment;
        let held = frame.segments.is_none();
        if let Some(poses) = &frame.segments {
            if self.tf.has_sinks() {
                self.tf
                    .log_with_meta(&tf_message(time_ns, &frame.skeleton, poses), at);
            }
            self.last_pose.insert(garment, poses.clone());
        }
        if self.skeleton.has_sinks()
            && let Some(poses) = self.last_pose.get(&garment)
            && poses.len() == frame.skeleton.segment_count()
        {
            self.skeleton
                .log_with_meta(&scene_update(frame, poses, held), at);
        }
        Ok(())
    }

    fn diagnostics(&mut self, message: &DiagnosticsMessage) -> Result<(), String> {
        self.diagnostics.log_with_meta(
            &message.json,
            PartialMetadata::with_log_time(message.time_ns),
        );
        Ok(())
    }

    fn finish(&mut self) -> Result<(), String> {
        let (Some(runtime), Some(server)) = (self.runtime.take(), self.server.take()) else {
            return Ok(());
        };
        let stopping = server.stop();
        let stopped =
            runtime.block_on(async { tokio::time::timeout(STOP_TIMEOUT, stopping.wait()).await });
        runtime.shutdown_timeout(Duration::from_millis(500));
        stopped.map_err(|_| {
            format!("the Foxglove server's clients did not close within {STOP_TIMEOUT:?}")
        })
    }
}

impl Drop for FoxgloveSink {
    fn drop(&mut self) {
        // Without `finish` (an output that never started): stop without waiting, which is
        // allowed on any thread, an async one included.
        if let Some(runtime) = self.runtime.take() {
            drop(self.server.take());
            runtime.shutdown_background();
        }
    }
}

fn color([r, g, b, a]: [f64; 4]) -> Color {
    Color { r, g, b, a }
}

fn point(p: &nalgebra::Point3<f64>) -> Point3 {
    Point3 {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

/// The skeleton of one frame as a `foxglove.SceneUpdate`: one entity `garment/<id>` in the
/// `world` frame (ENU, m, the frames of `/tf`) with one line list — per segment its bone
/// (origin to bone end), then per joint whose child sits neither at its parent's bone end nor
/// at its origin (shoulders, hips) the link from the parent's origin to the child's origin —
/// and one sphere
/// per joint at its child segment's origin, in the joint order of `/pose/joints`, coloured
/// by validity. `held`: the poses are an earlier frame's (this one lacks a joint or the head).
pub fn scene_update(frame: &OutputFrame, poses: &[SegmentPose], held: bool) -> SceneUpdate {
    let skeleton: &Skeleton = &frame.skeleton;
    let mut points = Vec::with_capacity(4 * skeleton.segment_count());
    for pose in poses {
        points.extend([point(&pose.origin), point(&pose.bone_end)]);
    }
    let mut spheres = Vec::with_capacity(skeleton.joint_count());
    for (joint, angle) in skeleton.joints().zip(&frame.joints.joints) {
        let (parent, child) = (&poses[joint.parent], &poses[joint.child]);
        let apart = |p: &nalgebra::Point3<f64>| (child.origin - p).norm() > 1e-3;
        if apart(&parent.bone_end) && apart(&parent.origin) {
            points.extend([point(&parent.origin), point(&child.origin)]);
        }
        let valid = angle.valid && !angle.fallback;
        spheres.push(SpherePrimitive {
            pose: Some(Pose {
                position: Some(Vector3 {
                    x: child.origin.x,
                    y: child.origin.y,
                    z: child.origin.z,
                }),
                orientation: Some(Quaternion {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                    w: 1.0,
                }),
            }),
            size: Some(Vector3 {
                x: JOINT_DIAMETER_M,
                y: JOINT_DIAMETER_M,
                z: JOINT_DIAMETER_M,
            }),
            color: Some(color(if valid { VALID_COLOR } else { INVALID_COLOR })),
        });
    }
    let lines = LinePrimitive {
        r#type: line_primitive::Type::LineList as i32,
        pose: Some(Pose {
            position: Some(Vector3::default()),
            orientation: Some(Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            }),
        }),
        thickness: BONE_THICKNESS_M,
        scale_invariant: false,
        points,
        color: Some(color(BONE_COLOR)),
        colors: Vec::new(),
        indices: Vec::new(),
    };
    let time_ns = frame.joints.time_ns;
    let metadata = [
        ("garment", frame.joints.garment.to_string()),
        ("frame", frame.joints.frame.to_string()),
        ("estimator", frame.joints.estimator.clone()),
        ("calibrated", frame.joints.calibrated.to_string()),
        ("held", held.to_string()),
    ]
    .into_iter()
    .map(|(key, value)| KeyValuePair {
        key: key.to_owned(),
        value,
    })
    .collect();
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(Timestamp::new(
                (time_ns / 1_000_000_000) as u32,
                (time_ns % 1_000_000_000) as u32,
            )),
            frame_id: "world".to_owned(),
            id: format!("garment/{}", frame.joints.garment),
            lifetime: Some(FoxgloveDuration::new(0, 0)),
            frame_locked: false,
            metadata,
            spheres,
            lines: vec![lines],
            ..SceneEntity::default()
        }],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use foxglove::Decode;
    use mocap_kinematics::{forward_kinematics, from_euler_zyx_deg};
    use mocap_pipeline::{JointAngle, JointFrame};
    use nalgebra::UnitQuaternion;

    fn frame(fallback_joint: Option<usize>) -> (OutputFrame, Vec<SegmentPose>) {
        let skeleton = Arc::new(Skeleton::default_13());
        let q: Vec<UnitQuaternion<f64>> = (0..skeleton.joint_count())
            .map(|k| from_euler_zyx_deg([10.0 * k as f64, 5.0, -3.0]))
            .collect();
        let mut poses = vec![SegmentPose::default(); skeleton.segment_count()];
        forward_kinematics(
            &skeleton,
            &UnitQuaternion::identity(),
            &nalgebra::Point3::new(0.0, 0.0, 1.45),
            &q,
            &mut poses,
        )
        .unwrap();
        let joints = skeleton
            .joints()
            .map(|j| JointAngle::new(j.name, Some(q[j.index]), fallback_joint == Some(j.index)))
            .collect();
        let frame = OutputFrame {
            joints: JointFrame {
                frame: 7,
                time_ns: 1_700_000_000_250_000_000,
                garment: 3,
                estimator: "baseline".into(),
                calibrated: true,
                joints,
            },
            skeleton,
            calibration: None,
            segments: Some(poses.clone()),
            emitted_ns: 0,
        };
        (frame, poses)
    }

    #[test]
    fn the_skeleton_is_bones_and_coloured_joints() {
        let (frame, poses) = frame(Some(2));
        let update = scene_update(&frame, &poses, false);
        let mut bytes = Vec::new();
        foxglove::Encode::encode(&update, &mut bytes).unwrap();
        let update = SceneUpdate::decode(bytes.as_slice()).unwrap();
        let entity = &update.entities[0];
        assert_eq!(
            (entity.id.as_str(), entity.frame_id.as_str()),
            ("garment/3", "world")
        );
        let stamp = entity.timestamp.unwrap();
        assert_eq!((stamp.sec(), stamp.nsec()), (1_700_000_000, 250_000_000));
        assert_eq!(entity.spheres.len(), 12);
        let red: Vec<usize> = (0..12)
            .filter(|&k| entity.spheres[k].color == Some(color(INVALID_COLOR)))
            .collect();
        assert_eq!(red, [2]);
        // 13 bones, and the links to the shoulders and hips (default_13 attaches the arms
        // beside the chest's origin and the legs beside the pelvis's bone end).
        let lines = &entity.lines[0];
        assert_eq!(lines.r#type, line_primitive::Type::LineList as i32);
        assert_eq!(lines.points.len(), 2 * (13 + 4));
        let skeleton = Skeleton::default_13();
        let left_forearm = skeleton.segment_index("left_forearm").unwrap();
        for (k, p) in lines.points.iter().enumerate().take(26) {
            let pose = &poses[k / 2];
            let expected = if k % 2 == 0 {
                pose.origin
            } else {
                pose.bone_end
            };
            assert!(
                (p.x - expected.x).abs() + (p.y - expected.y).abs() + (p.z - expected.z).abs()
                    < 1e-12
            );
        }
        // The elbow's sphere sits at the forearm's origin.
        let elbow = skeleton.joints().find(|j| j.name == "left_elbow").unwrap();
        let at = entity.spheres[elbow.index].pose.unwrap().position.unwrap();
        assert!((at.x - poses[left_forearm].origin.x).abs() < 1e-12);
    }
}
