//! The service configuration: one TOML file (every setting optional, with the defaults
//! below; `mocapd.example.toml` at the repository root lists them all), overridden by
//! command-line flags. Unknown keys are errors, so a typo never silently does nothing.
//!
//! Secrets (`http.token`, a garment's `key_hex`) are [`Secret`]s: `Debug` and serialisation
//! print `<redacted>`, so neither the log nor the `config` metadata of a recording holds one.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use mocap_kinematics::{CalibrationPose, CalibrationSettings, Skeleton};
use serde::{Deserialize, Serialize};

use mocap_pipeline::{
    AutoCalibrationSettings, EstimatorKind, PipelineSettings, clock::ClockSettings,
    node::ReorderSettings,
};

/// UDP port the garment nodes send to by default.
pub const DEFAULT_GARMENT_PORT: u16 = 9750;
/// Loopback port of the HTTP control and status API by default.
pub const DEFAULT_HTTP_PORT: u16 = 9751;
/// Shortest API token accepted, characters.
pub const MIN_TOKEN_LEN: usize = 16;

mod validate;

/// A secret setting (an API token, a garment key): shown and serialised as `<redacted>`;
/// [`expose`](Self::expose) gives the value to the code that needs it.
#[derive(Clone, PartialEq, Eq, Deserialize)]
#[serde(transparent)]
pub struct Secret(String);

impl Secret {
    /// A secret holding `value`.
    pub fn new(value: impl Into<String>) -> Self {
        Self(value.into())
    }

    /// The value itself.
    pub fn expose(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("<redacted>")
    }
}

impl Serialize for Secret {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str("<redacted>")
    }
}

/// Why a configuration was refused: one line naming the problem.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for this schema.
    #[error("config {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the line.
        message: String,
    },
    /// A value is out of range.
    #[error("config: `{key}` = {value}: {expected}")]
    Invalid {
        /// The key.
        key: &'static str,
        /// Its value.
        value: String,
        /// What it must be.
        expected: &'static str,
    },
    /// A `[[garments]]` entry is wrong.
    #[error("config: garment {id}: {message}")]
    Garment {
        /// The garment id.
        id: u16,
        /// What is wrong (never the key itself).
        message: String,
    },
    /// The skeleton could not be loaded.
    #[error("config: skeleton {name}: {message}")]
    Skeleton {
        /// The name or path given.
        name: String,
        /// Why it failed.
        message: String,
    },
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// `default_13`, `default_13_2imu`, `default_15`, or a path to a skeleton TOML file.
    pub skeleton: String,
    /// Where the garment's datagrams arrive.
    pub network: NetworkConfig,
    /// `[[garments]]`: the garments this hub serves, by protocol garment id (none listed:
    /// `network.garment_id`, or the first garment heard).
    pub garments: Vec<GarmentConfig>,
    /// Frame clock, reorder window, timeouts.
    pub pipeline: PipelineConfig,
    /// Sensor fusion.
    pub fusion: FusionConfig,
    /// Calibration.
    pub calibration: CalibrationConfig,
    /// Which estimator produces the joint angles.
    pub estimator: EstimatorConfig,
    /// Where joint angles go.
    pub output: OutputConfig,
    /// MCAP recording.
    pub recording: RecordingConfig,
    /// HTTP control and status API.
    pub http: HttpConfig,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            skeleton: "default_13".into(),
            network: NetworkConfig::default(),
            garments: Vec::new(),
            pipeline: PipelineConfig::default(),
            fusion: FusionConfig::default(),
            calibration: CalibrationConfig::default(),
            estimator: EstimatorConfig::default(),
            output: OutputConfig::default(),
            recording: RecordingConfig::default(),
            http: HttpConfig::default(),
        }
    }
}

/// `[network]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NetworkConfig {
    /// Address to receive garment datagrams on; all interfaces by default, since the garment
    /// is on the WiFi.
    pub bind: SocketAddr,
    /// Socket receive buffer requested, bytes (Linux caps it at `net.core.rmem_max`; the
    /// granted size is logged at start-up).
    pub receive_buffer_bytes: usize,
    /// Accept only this garment id (by default the garments of `[[garments]]`, or the
    /// first garment heard when none are listed); others are counted as foreign.
    pub garment_id: Option<u16>,
    /// Datagrams that may wait between the socket and the frame loop before new ones are
    /// dropped (and counted as `ingest_dropped`); the socket is never blocked.
    pub ingest_queue: usize,
}

/// One `[[garments]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GarmentConfig {
    /// The protocol garment id (docs/protocol.md, header `garment_id`).
    pub id: u16,
    /// The garment's key, 64 hex digits (`openssl rand -hex 32`): when set, only its
    /// authenticated (version 2) datagrams with a valid tag and a new sequence number are
    /// admitted (docs/protocol.md, "Authenticated variant").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub key_hex: Option<Secret>,
    /// Its skeleton, as the top-level `skeleton` (default: that one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skeleton: Option<String>,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        Self {
            bind: SocketAddr::from(([0, 0, 0, 0], DEFAULT_GARMENT_PORT)),
            receive_buffer_bytes: 4 << 20,
            garment_id: None,
            ingest_queue: 8192,
        }
    }
}

/// `[pipeline]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    /// Wait this long after a frame's time for late datagrams before building it, ms.
    pub jitter_delay_ms: f64,
    /// A sensor silent this long is missing, ms.
    pub sensor_timeout_ms: f64,
    /// Hold a sensor's newest reading this long when the next is late, ms.
    pub hold_ms: f64,
    /// Reading history per sensor, ms.
    pub history_ms: f64,
    /// Datagrams held per node while waiting for a missing one.
    pub reorder_window: usize,
    /// Longest a datagram waits for an earlier one, ms.
    pub reorder_max_hold_ms: f64,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        let p = PipelineSettings::default();
        let r = ReorderSettings::default();
        Self {
            jitter_delay_ms: p.jitter_delay_ms,
            sensor_timeout_ms: p.sensor_timeout_ms,
            hold_ms: p.hold_ms,
            history_ms: p.history_ms,
            reorder_window: r.window,
            reorder_max_hold_ms: r.max_hold_ns as f64 / 1e6,
        }
    }
}

/// Fusion filter mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FusionMode {
    /// Madgwick's filter with the robust additions (bias, disturbance rejection).
    Robust,
    /// The textbook Madgwick MARG filter.
    Madgwick,
}

/// `[fusion]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FusionConfig {
    /// `robust` (default) or `madgwick`.
    pub mode: FusionMode,
    /// Madgwick's β, rad/s (madgwick mode).
    pub beta: f64,
    /// Heading correction time constant, s (robust mode).
    pub heading_time_constant_s: f64,
    /// Inclination correction time constant, s (robust mode).
    pub gravity_time_constant_s: f64,
}

impl Default for FusionConfig {
    fn default() -> Self {
        let robust = mocap_fusion::RobustSettings::default();
        Self {
            mode: FusionMode::Robust,
            beta: mocap_fusion::DEFAULT_MADGWICK_BETA,
            heading_time_constant_s: robust.heading_time_constant_s.unwrap_or(20.0),
            gravity_time_constant_s: robust.gravity_time_constant_s.unwrap_or(2.5),
        }
    }
}

/// `[calibration]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationConfig {
    /// Calibrate on the first held pose without being asked.
    pub automatic: bool,
    /// `t_pose` (default) or `n_pose`.
    pub pose: CalibrationPose,
    /// Length of the still window, s.
    pub window_s: f64,
    /// Largest sensor rotation within the window, degrees.
    pub max_motion_deg: f64,
    /// Largest gyroscope magnitude of a still sensor, rad/s.
    pub still_gyro_rad_s: f64,
}

impl Default for CalibrationConfig {
    fn default() -> Self {
        let a = AutoCalibrationSettings::default();
        Self {
            automatic: a.automatic,
            pose: a.calibration.pose,
            window_s: a.window_s,
            max_motion_deg: a.calibration.max_deviation_deg,
            still_gyro_rad_s: a.still_gyro_rad_s,
        }
    }
}

/// `[estimator]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorConfig {
    /// `baseline`, `hybrid` or `e2e`.
    pub kind: EstimatorKind,
    /// ONNX model for `hybrid` or `e2e` (by default the shipped model for the skeleton,
    /// `<kind>_<skeleton>.onnx`, looked up as `crate::models` describes).
    pub model: Option<PathBuf>,
    /// Folder searched first for the shipped models (then the executable's
    /// `../share/mocapd/models` and `models/` beside it, then `models/` in the working
    /// directory).
    pub models_dir: Option<PathBuf>,
    /// The garment the hub serves (`tight`, `loose`, `extreme`): without `model`, its own
    /// shipped file runs, `<kind>_<skeleton>_<garment>.onnx` — the same network with gate
    /// floors chosen on that garment, which keeps more of the correction than the file for
    /// every garment (`crate::models::model_path`).
    pub garment: Option<String>,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            kind: EstimatorKind::Baseline,
            model: None,
            models_dir: None,
            garment: None,
        }
    }
}

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputConfig {
    /// Write joint angles as JSON lines on stdout.
    pub stdout: bool,
    /// Also append them to this file.
    pub jsonl: Option<PathBuf>,
    /// Send each frame as one JSON datagram to these addresses (docs/output.md).
    pub udp_targets: Vec<SocketAddr>,
    /// Drive a VMC protocol receiver (VSeeFace, Warudo, the Blender and Unity add-ons) at
    /// this address: one OSC bundle per frame (docs/output.md, "VMC").
    pub vmc: Option<SocketAddr>,
    /// Drive VRChat's full-body IK with OSC trackers (docs/output.md, "VRChat").
    pub vrchat: VrchatConfig,
    /// Serve the live topics to the Foxglove app (docs/output.md, "Foxglove live").
    pub foxglove: FoxgloveConfig,
    /// Publish frames and the hub's status to an MQTT broker (docs/output.md, "MQTT").
    pub mqtt: MqttConfig,
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self {
            stdout: true,
            jsonl: None,
            udp_targets: Vec::new(),
            vmc: None,
            vrchat: VrchatConfig::default(),
            foxglove: FoxgloveConfig::default(),
            mqtt: MqttConfig::default(),
        }
    }
}

/// `[output.foxglove]`: a Foxglove WebSocket server with the recording's topics, live.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FoxgloveConfig {
    /// Address the server listens on (e.g. 127.0.0.1:8765, Foxglove's usual port); none:
    /// off. It only publishes (no client may publish, call services or set parameters), but
    /// what it shows is the wearer's movement: keep it on loopback unless the network is
    /// trusted.
    pub listen: Option<SocketAddr>,
}

/// `[output.mqtt]`: each frame to `mocapd/<hub>/<garment>/joints`, a retained status on
/// `mocapd/<hub>/status`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MqttConfig {
    /// The broker, `mqtt://HOST[:PORT]` (port 1883 by default; plain TCP, no TLS); none: off.
    pub url: Option<String>,
    /// The hub's name in the topics, one topic level (no `/`, `+`, `#` or spaces); by
    /// default the machine's host name, with every other character than letters, digits,
    /// `-`, `_` and `.` made `-`.
    pub hub: Option<String>,
    /// The MQTT client id (default `mocapd-<hub>`): unique per broker, or the broker drops
    /// the other connection of the same id.
    pub client_id: Option<String>,
    /// User name, when the broker asks for one.
    pub username: Option<String>,
    /// Its password (sent only with `username`; never logged).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub password: Option<Secret>,
}

/// `[output.vrchat]`: VRChat OSC trackers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VrchatConfig {
    /// VRChat's OSC input (127.0.0.1:9000 on the PC that runs it); none: off.
    pub target: Option<SocketAddr>,
    /// The trackers sent, as trackers 1, 2, … in this order (at most 8; hip, chest,
    /// left_foot, right_foot, left_knee, right_knee, left_elbow, right_elbow).
    pub trackers: Vec<crate::vrchat::Tracker>,
    /// The wearer's height, metres: the skeleton's positions are scaled to it.
    pub user_height_m: f64,
}

impl Default for VrchatConfig {
    fn default() -> Self {
        Self {
            target: None,
            trackers: crate::vrchat::Tracker::DEFAULT.to_vec(),
            user_height_m: 1.7,
        }
    }
}

/// `[recording]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordingConfig {
    /// MCAP file to record to from the start (none: only when started over HTTP). Set by
    /// the operator, so it may be anywhere.
    pub path: Option<PathBuf>,
    /// The folder of the recordings started over HTTP (`POST /recording/start` names a file
    /// in it, never a path); created when the first one starts. Relative to the working
    /// directory.
    pub dir: PathBuf,
    /// Records that may wait for the disk before new ones are dropped (and counted).
    pub queue: usize,
}

impl Default for RecordingConfig {
    fn default() -> Self {
        Self {
            path: None,
            dir: PathBuf::from("recordings"),
            queue: 4096,
        }
    }
}

/// `[http]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HttpConfig {
    /// Address of the control and status API; loopback by default (it can start
    /// recordings and recalibrate). `enabled = false` turns it off.
    pub bind: SocketAddr,
    /// Serve the API.
    pub enabled: bool,
    /// Serve the live 3D view at `GET /` (its frames at `GET /live`).
    pub live_view: bool,
    /// Bearer token that every `POST` must carry (`Authorization: Bearer <token>`); required
    /// when `bind` is not a loopback address. `MOCAPD_API_TOKEN` or `--api-token` set it too.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub token: Option<Secret>,
}

impl Default for HttpConfig {
    fn default() -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], DEFAULT_HTTP_PORT)),
            enabled: true,
            live_view: true,
            token: None,
        }
    }
}

impl Config {
    /// Read and validate a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.into(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parse and validate config text (`origin` names it in errors).
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.into(),
            message: e
                .to_string()
                .lines()
                .filter(|l| !l.trim().is_empty())
                .collect::<Vec<_>>()
                .join(": "),
        })?;
        config.validate()?;
        Ok(config)
    }

    /// The skeleton named or pointed to by `skeleton`.
    pub fn load_skeleton(&self) -> Result<Skeleton, ConfigError> {
        skeleton_by_name(&self.skeleton)
    }

    /// The configuration as TOML for people (a recording's `config` metadata), secrets
    /// redacted.
    pub fn to_redacted_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// The pipeline settings this config describes.
    pub fn pipeline_settings(&self) -> PipelineSettings {
        let mut fusion = match self.fusion.mode {
            FusionMode::Robust => mocap_fusion::Settings::robust(),
            FusionMode::Madgwick => mocap_fusion::Settings::madgwick(self.fusion.beta),
        };
        if let Some(robust) = fusion.robust.as_mut() {
            robust.heading_time_constant_s = Some(self.fusion.heading_time_constant_s);
            robust.gravity_time_constant_s = Some(self.fusion.gravity_time_constant_s);
        }
        let calibration = AutoCalibrationSettings {
            automatic: self.calibration.automatic,
            window_s: self.calibration.window_s,
            still_gyro_rad_s: self.calibration.still_gyro_rad_s,
            calibration: CalibrationSettings {
                pose: self.calibration.pose,
                max_deviation_deg: self.calibration.max_motion_deg,
                ..CalibrationSettings::default()
            },
            ..AutoCalibrationSettings::default()
        };
        PipelineSettings {
            jitter_delay_ms: self.pipeline.jitter_delay_ms,
            sensor_timeout_ms: self.pipeline.sensor_timeout_ms,
            hold_ms: self.pipeline.hold_ms,
            history_ms: self.pipeline.history_ms,
            reorder: ReorderSettings {
                window: self.pipeline.reorder_window,
                max_hold_ns: (self.pipeline.reorder_max_hold_ms * 1e6) as u64,
                ..ReorderSettings::default()
            },
            clock: ClockSettings::default(),
            fusion,
            calibration,
            garment_id: self.network.garment_id,
        }
    }
}

/// A shipped skeleton by name, or a skeleton file by path.
pub fn skeleton_by_name(name: &str) -> Result<Skeleton, ConfigError> {
    match name {
        "default_13" => Ok(Skeleton::default_13()),
        "default_13_2imu" => Ok(Skeleton::default_13_2imu()),
        "default_15" => Ok(Skeleton::default_15()),
        path => Skeleton::from_path(path).map_err(|e| ConfigError::Skeleton {
            name: name.into(),
            message: e.to_string(),
        }),
    }
}

#[cfg(test)]
mod tests;
