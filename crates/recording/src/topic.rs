//! The topics of a mocapd recording (ARCHITECTURE.md, "MCAP topics") and their
//! schemas, and the names of the metadata records.

/// A JSON Schema (or other) that describes a topic's messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Schema {
    /// Schema name, e.g. `foxglove.FrameTransforms` (Foxglove picks its panels by it).
    pub name: &'static str,
    /// Schema encoding (MCAP registry), e.g. `jsonschema`.
    pub encoding: &'static str,
    /// The schema text.
    pub text: &'static str,
}

/// One MCAP topic: its channel's name, message encoding and schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Topic {
    /// Topic name, e.g. `/pose/joints`.
    pub name: &'static str,
    /// Message encoding of the channel (`json`, or [`GARMENT_DATAGRAM_ENCODING`]).
    pub message_encoding: &'static str,
    /// The schema, `None` for a schemaless custom encoding.
    pub schema: Option<Schema>,
    /// One line on what the topic carries, stored as the channel's `description` metadata.
    pub description: &'static str,
}

/// Message encoding of `/garment/datagram`: each message is one UDP datagram's payload,
/// byte for byte as the hub received it, in the garment wire format v1 of
/// docs/protocol.md (decode with `mocap_protocol::decode`). Datagrams that failed to decode
/// are recorded too, so a replay sees every fault the live run saw. There is no schema: the
/// format is binary and versioned by its own magic and version fields.
pub const GARMENT_DATAGRAM_ENCODING: &str = "mocapd.garment.v1";

const fn json_schema(name: &'static str, text: &'static str) -> Option<Schema> {
    Some(Schema {
        name,
        encoding: "jsonschema",
        text,
    })
}

/// `/garment/datagram`: every received datagram, bytes as received; log time = hub receive
/// time (publish time likewise).
pub const GARMENT_DATAGRAM: Topic = Topic {
    name: "/garment/datagram",
    message_encoding: GARMENT_DATAGRAM_ENCODING,
    schema: None,
    description: "garment UDP datagrams as received (docs/protocol.md v1); log time = hub receive time",
};

/// `/fusion/orientation`: every IMU's fused orientation at each frame time.
pub const FUSION_ORIENTATION: Topic = Topic {
    name: "/fusion/orientation",
    message_encoding: "json",
    schema: json_schema(
        "mocapd.SensorOrientations",
        include_str!("schemas/mocapd.SensorOrientations.json"),
    ),
    description: "per-IMU fused orientation at frame times",
};

/// `/pose/joints`: the estimated joint rotations of each frame (the pipeline's `JointFrame`).
pub const POSE_JOINTS: Topic = Topic {
    name: "/pose/joints",
    message_encoding: "json",
    schema: json_schema(
        "mocapd.JointFrame",
        include_str!("schemas/mocapd.JointFrame.json"),
    ),
    description: "estimated joint rotations per frame (quaternion and Euler degrees), validity, estimator",
};

/// `/tf`: `foxglove.FrameTransforms` with the official JSON schema (foxglove-sdk,
/// `schemas/jsonschema/FrameTransforms.json`), so Foxglove's 3D panel shows the skeleton.
pub const TF: Topic = Topic {
    name: "/tf",
    message_encoding: "json",
    schema: json_schema(
        "foxglove.FrameTransforms",
        include_str!("schemas/foxglove.FrameTransforms.json"),
    ),
    description: "segment frames as foxglove.FrameTransforms",
};

/// `/diagnostics`: packet counters, frame latency, recording health.
pub const DIAGNOSTICS: Topic = Topic {
    name: "/diagnostics",
    message_encoding: "json",
    schema: json_schema(
        "mocapd.Diagnostics",
        include_str!("schemas/mocapd.Diagnostics.json"),
    ),
    description: "packet counters, frame latency and recording health",
};

/// `/truth/segments`: simulator ground truth, segment orientations and origins.
pub const TRUTH_SEGMENTS: Topic = Topic {
    name: "/truth/segments",
    message_encoding: "json",
    schema: json_schema(
        "mocapd.TruthSegments",
        include_str!("schemas/mocapd.TruthSegments.json"),
    ),
    description: "simulator ground truth: segment orientations and origins",
};

/// `/truth/joints`: simulator ground truth, the joint rotations.
pub const TRUTH_JOINTS: Topic = Topic {
    name: "/truth/joints",
    message_encoding: "json",
    schema: json_schema(
        "mocapd.TruthJoints",
        include_str!("schemas/mocapd.TruthJoints.json"),
    ),
    description: "simulator ground truth: joint rotations",
};

/// `/truth/sensors`: simulator ground truth, per-IMU displacement, orientation, position and
/// IR gap.
pub const TRUTH_SENSORS: Topic = Topic {
    name: "/truth/sensors",
    message_encoding: "json",
    schema: json_schema(
        "mocapd.TruthSensors",
        include_str!("schemas/mocapd.TruthSensors.json"),
    ),
    description: "simulator ground truth: per-IMU displacement, orientation, position, IR gap",
};

/// `/hub/request`: an operator's request (`POST /calibrate`) with the frame it took effect
/// at; a replay applies each at its frame. Log time = when the hub took it.
pub const HUB_REQUEST: Topic = Topic {
    name: "/hub/request",
    message_encoding: "json",
    schema: json_schema(
        "mocapd.HubRequest",
        include_str!("schemas/mocapd.HubRequest.json"),
    ),
    description: "operator requests (calibrate, heading reset) and the frame each took effect at",
};

/// Every standard topic.
pub const ALL_TOPICS: [Topic; 9] = [
    GARMENT_DATAGRAM,
    HUB_REQUEST,
    FUSION_ORIENTATION,
    POSE_JOINTS,
    TF,
    DIAGNOSTICS,
    TRUTH_SEGMENTS,
    TRUTH_JOINTS,
    TRUTH_SENSORS,
];

/// The standard topic called `name`.
pub fn topic_by_name(name: &str) -> Option<&'static Topic> {
    ALL_TOPICS.iter().find(|t| t.name == name)
}

/// Names of the metadata records (each a name → string map) and the keys they use.
pub mod metadata {
    /// `trial`: how a simulated recording was made. Keys: `spec` (the `mocap_sim::TrialSpec`
    /// as JSON), `motion` (a motion name or `bvh`), `bvh_file`, `rig`, `seconds`,
    /// `duration_s`, `imus_per_segment`, `population_seed`.
    pub const TRIAL: &str = "trial";
    /// `skeleton`: key `toml`, the skeleton file the recording was made with
    /// (`mocap_kinematics::Skeleton::to_toml_string`).
    pub const SKELETON: &str = "skeleton";
    /// `nodes`: key `json`, the garment nodes and their IMUs (`mocap_sim::NodeInfo` list).
    pub const NODES: &str = "nodes";
    /// `pipeline_settings`: key `json`, the versioned pipeline settings and estimator of
    /// the run (`mocap_pipeline::PipelineSettingsRecord`); what a replay rebuilds from.
    pub const PIPELINE_SETTINGS: &str = "pipeline_settings";
    /// `config`: the service configuration in force (key `toml`), for people reading the
    /// file; replay reads [`PIPELINE_SETTINGS`] (or, in recordings made before it existed,
    /// the pipeline sections of this, see `legacy`).
    pub const CONFIG: &str = "config";
    /// `calibration`: a calibration result (key `json`); one record per calibration.
    pub const CALIBRATION: &str = "calibration";
    /// `models`: model names and hashes of the learned estimators.
    pub const MODELS: &str = "models";
    /// `versions`: `mocapd`, `protocol` and `mcap` versions that wrote the file.
    pub const VERSIONS: &str = "versions";
    /// `inference`: key [`TRACT_512_BIT_KERNELS`], `true` or `false`: whether the live run
    /// planned its networks with tract's 512-bit `f32` kernels; a replay plans with the
    /// same width, so its networks round as the live run's did.
    pub const INFERENCE: &str = "inference";
    /// The key of [`INFERENCE`].
    pub const TRACT_512_BIT_KERNELS: &str = "tract_512_bit_kernels";
}
