//! The feature spec: the one definition of the model's input and output layouts.

use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::canonical::{canonical_json, sha256_hex};
use crate::error::SpecError;
use crate::skeleton::SkeletonLayout;

/// The spec format this build writes and reads.
pub const SPEC_VERSION: u32 = 1;

/// Values per IMU without the orientation feature: acc x,y,z, gyr x,y,z, mag x,y,z, temp.
const RAW_IMU_CHANNELS: usize = 10;
/// Values of the orientation feature: a quaternion `[w, x, y, z]`.
const ORIENTATION_CHANNELS: usize = 4;
/// Euler angles per rotation output, in the conventions' order `[z, y, x]`.
const EULER_AXES: [&str; 3] = ["z", "y", "x"];

/// Which orientation feature each IMU contributes besides its raw readings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OrientationFeature {
    /// None: the paper's raw super-vector (Sec. "Method 1").
    None,
    /// The fused orientation relative to the root (head) sensor,
    /// `q_root_sensor = q_earth_root⁻¹ · q_earth_sensor`, as `[w, x, y, z]` with `w ≥ 0`.
    /// Heading-invariant; this goes beyond the paper.
    RelativeToRoot,
}

/// What a network predicts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputKind {
    /// The hybrid (paper, method 1): per IMU the displacement from its calibration value,
    /// `q_segment_sensor_calibration⁻¹ · q_segment_sensor`, as Euler `[z, y, x]` rad.
    Displacement,
    /// End-to-end (paper, method 2): per joint `q_parent_child` as Euler `[z, y, x]` rad.
    Joints,
}

impl OutputKind {
    /// The name used in files and metadata: `displacement` or `joints`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Displacement => "displacement",
            Self::Joints => "joints",
        }
    }

    /// Parses [`OutputKind::as_str`]'s names.
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "displacement" => Some(Self::Displacement),
            "joints" => Some(Self::Joints),
            _ => None,
        }
    }
}

/// The parameters a [`FeatureSpec`] is built from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FeatureParams {
    /// IMUs per segment, 1 or 2 (count).
    pub imus_per_segment: usize,
    /// Whether each segment's IR gap reading (mm) is an input.
    pub ir: bool,
    /// The value (mm) that stands in for a missing IR reading; an integer so that the
    /// spec's canonical JSON holds no floats.
    pub ir_fill_mm: u32,
    /// The orientation feature per IMU.
    pub orientation: OrientationFeature,
    /// Context window length (frames, oldest to newest, the newest being the current one).
    pub window: usize,
    /// Frame rate of the frame clock (Hz).
    pub frame_rate_hz: u32,
}

impl Default for FeatureParams {
    /// The paper's best-documented input: 1 IMU + IR per segment, raw readings only,
    /// a 7-frame window at 30 fps.
    fn default() -> Self {
        Self {
            imus_per_segment: 1,
            ir: true,
            ir_fill_mm: 10,
            orientation: OrientationFeature::None,
            window: 7,
            frame_rate_hz: 30,
        }
    }
}

impl FeatureParams {
    fn validate(&self) -> Result<(), SpecError> {
        if !(1..=2).contains(&self.imus_per_segment) {
            return Err(SpecError::ImusPerSegment(self.imus_per_segment));
        }
        if self.window == 0 {
            return Err(SpecError::EmptyWindow(self.window));
        }
        if self.frame_rate_hz == 0 {
            return Err(SpecError::FrameRate(self.frame_rate_hz));
        }
        Ok(())
    }
}

/// The explicit, ordered input and output layouts of the learned estimators, built from a
/// skeleton and [`FeatureParams`], serialised as canonical JSON (`feature_spec.json`) and
/// identified by the SHA-256 of that JSON.
///
/// Per frame, segment-major: for each segment, for each IMU, `acc.{x,y,z}` (m/s²),
/// `gyr.{x,y,z}` (rad/s), `mag.{x,y,z}` (µT), `temp` (°C) and, if enabled,
/// `orient.{w,x,y,z}`; then the segment's `ir` gap (mm). The model input is
/// `window × channels_per_frame` values, oldest frame first (the paper's 11 · 13 · 7 = 1001
/// for 1 IMU + IR).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FeatureSpec {
    skeleton: SkeletonLayout,
    params: FeatureParams,
    channels: Vec<String>,
    displacement: Vec<String>,
    joints: Vec<String>,
    json: String,
    hash: String,
}

/// The serialised form; field names are the JSON keys.
#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecDocument {
    version: u32,
    skeleton: String,
    segments: Vec<String>,
    joints: Vec<String>,
    imus_per_segment: usize,
    ir: bool,
    ir_fill_mm: u32,
    orientation: OrientationFeature,
    window: usize,
    frame_rate_hz: u32,
    channels: Vec<String>,
    outputs: OutputsDocument,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct OutputsDocument {
    displacement: Vec<String>,
    joints: Vec<String>,
}

impl FeatureSpec {
    /// Builds the spec for `skeleton` with `params`, validating both.
    pub fn new(skeleton: SkeletonLayout, params: FeatureParams) -> Result<Self, SpecError> {
        params.validate()?;
        let mut channels = Vec::new();
        let mut displacement = Vec::new();
        for segment in &skeleton.segments {
            for imu in 0..params.imus_per_segment {
                let prefix = format!("{segment}.imu{imu}");
                for quantity in ["acc", "gyr", "mag"] {
                    for axis in ["x", "y", "z"] {
                        channels.push(format!("{prefix}.{quantity}.{axis}"));
                    }
                }
                channels.push(format!("{prefix}.temp"));
                if params.orientation == OrientationFeature::RelativeToRoot {
                    for part in ["w", "x", "y", "z"] {
                        channels.push(format!("{prefix}.orient.{part}"));
                    }
                }
                displacement.extend(EULER_AXES.iter().map(|a| format!("{prefix}.disp.{a}")));
            }
            if params.ir {
                channels.push(format!("{segment}.ir"));
            }
        }
        let joints = skeleton
            .joints
            .iter()
            .flat_map(|joint| EULER_AXES.iter().map(move |a| format!("{joint}.{a}")))
            .collect();
        let mut spec = Self {
            skeleton,
            params,
            channels,
            displacement,
            joints,
            json: String::new(),
            hash: String::new(),
        };
        spec.json = canonical_json(&json!(spec.document()));
        spec.hash = sha256_hex(spec.json.as_bytes());
        Ok(spec)
    }

    /// The default skeleton with default parameters (1001 inputs).
    pub fn paper_default() -> Self {
        Self::new(SkeletonLayout::default_13(), FeatureParams::default())
            .expect("default parameters are valid")
    }

    fn document(&self) -> SpecDocument {
        SpecDocument {
            version: SPEC_VERSION,
            skeleton: self.skeleton.name.clone(),
            segments: self.skeleton.segments.clone(),
            joints: self.skeleton.joints.clone(),
            imus_per_segment: self.params.imus_per_segment,
            ir: self.params.ir,
            ir_fill_mm: self.params.ir_fill_mm,
            orientation: self.params.orientation,
            window: self.params.window,
            frame_rate_hz: self.params.frame_rate_hz,
            channels: self.channels.clone(),
            outputs: OutputsDocument {
                displacement: self.displacement.clone(),
                joints: self.joints.clone(),
            },
        }
    }

    /// Parses a spec and checks that its lists are exactly the ones its parameters define,
    /// so a hand-edited or foreign file cannot smuggle in another layout.
    pub fn from_json(text: &str) -> Result<Self, SpecError> {
        let document: SpecDocument =
            serde_json::from_str(text).map_err(|e| SpecError::Json(e.to_string()))?;
        if document.version != SPEC_VERSION {
            return Err(SpecError::UnsupportedVersion {
                found: document.version,
                supported: SPEC_VERSION,
            });
        }
        let skeleton =
            SkeletonLayout::from_owned(document.skeleton, document.segments, document.joints)?;
        let params = FeatureParams {
            imus_per_segment: document.imus_per_segment,
            ir: document.ir,
            ir_fill_mm: document.ir_fill_mm,
            orientation: document.orientation,
            window: document.window,
            frame_rate_hz: document.frame_rate_hz,
        };
        let spec = Self::new(skeleton, params)?;
        compare_lists("channels", &document.channels, &spec.channels)?;
        compare_lists(
            "outputs.displacement",
            &document.outputs.displacement,
            &spec.displacement,
        )?;
        compare_lists("outputs.joints", &document.outputs.joints, &spec.joints)?;
        Ok(spec)
    }

    /// The spec narrowed to `params` (fewer IMUs, no IR, no orientation, another window),
    /// as training selects channels by name. Equal to `FeatureSpec::new` with the same
    /// skeleton and `params`, so its hash is the one a model trained on it carries.
    pub fn select(&self, params: FeatureParams) -> Result<Self, SpecError> {
        let mine = &self.params;
        let refuse =
            |wanted: String, available: String| Err(SpecError::NotASubset { wanted, available });
        if params.imus_per_segment > mine.imus_per_segment {
            return refuse(
                format!("{} IMUs per segment", params.imus_per_segment),
                format!("{}", mine.imus_per_segment),
            );
        }
        if params.ir && !mine.ir {
            return refuse("IR".into(), "no IR".into());
        }
        if params.orientation != mine.orientation && params.orientation != OrientationFeature::None
        {
            return refuse(
                format!("orientation {:?}", params.orientation),
                format!("orientation {:?}", mine.orientation),
            );
        }
        if params.ir_fill_mm != mine.ir_fill_mm || params.frame_rate_hz != mine.frame_rate_hz {
            return refuse(
                format!(
                    "ir_fill_mm {} at {} Hz",
                    params.ir_fill_mm, params.frame_rate_hz
                ),
                format!(
                    "ir_fill_mm {} at {} Hz",
                    mine.ir_fill_mm, mine.frame_rate_hz
                ),
            );
        }
        Self::new(self.skeleton.clone(), params)
    }

    /// For each per-frame channel of `self`, its index among `parent`'s channels.
    pub fn channel_indices_in(&self, parent: &FeatureSpec) -> Result<Vec<usize>, SpecError> {
        self.channels
            .iter()
            .map(|name| {
                parent
                    .channels
                    .iter()
                    .position(|p| p == name)
                    .ok_or_else(|| SpecError::NotASubset {
                        wanted: format!("channel {name}"),
                        available: format!("the {} channels of its parent", parent.channels.len()),
                    })
            })
            .collect()
    }

    /// The canonical JSON (`feature_spec.json`).
    pub fn to_json(&self) -> &str {
        &self.json
    }

    /// Lower-case hex SHA-256 of [`FeatureSpec::to_json`].
    pub fn hash(&self) -> &str {
        &self.hash
    }

    /// The spec format version ([`SPEC_VERSION`]).
    pub fn version(&self) -> u32 {
        SPEC_VERSION
    }

    /// The skeleton the layouts are built for.
    pub fn skeleton(&self) -> &SkeletonLayout {
        &self.skeleton
    }

    /// The parameters the spec was built from.
    pub fn params(&self) -> &FeatureParams {
        &self.params
    }

    /// Context window length (frames).
    pub fn window(&self) -> usize {
        self.params.window
    }

    /// Per-frame channel names, in order.
    pub fn channels(&self) -> &[String] {
        &self.channels
    }

    /// Number of values per frame.
    pub fn channels_per_frame(&self) -> usize {
        self.channels.len()
    }

    /// Values per IMU in a frame (10, or 14 with the orientation feature).
    pub fn channels_per_imu(&self) -> usize {
        match self.params.orientation {
            OrientationFeature::None => RAW_IMU_CHANNELS,
            OrientationFeature::RelativeToRoot => RAW_IMU_CHANNELS + ORIENTATION_CHANNELS,
        }
    }

    /// Number of IMUs the spec reads (segments × IMUs per segment).
    pub fn imu_count(&self) -> usize {
        self.skeleton.segments.len() * self.params.imus_per_segment
    }

    /// Length of the flattened model input: `window × channels_per_frame`.
    pub fn input_len(&self) -> usize {
        self.params.window * self.channels.len()
    }

    /// Output channel names of a network of `kind`.
    pub fn outputs(&self, kind: OutputKind) -> &[String] {
        match kind {
            OutputKind::Displacement => &self.displacement,
            OutputKind::Joints => &self.joints,
        }
    }
}

fn compare_lists(
    list: &'static str,
    found: &[String],
    expected: &[String],
) -> Result<(), SpecError> {
    let length = found.len().max(expected.len());
    match (0..length).find(|&i| found.get(i) != expected.get(i)) {
        None => Ok(()),
        Some(index) => Err(SpecError::Inconsistent {
            list,
            index,
            found: found.get(index).cloned(),
            expected: expected.get(index).cloned(),
        }),
    }
}
