//! Static-pose calibration: each IMU's sensor-to-segment rotation `R_S^B` (the paper's
//! calibration values, which the baseline then assumes constant).

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::chain::segment_orientations_from_joints;
use crate::quat::{QuaternionMean, geodesic_angle, wxyz};
use crate::shape::{LengthMismatch, check_len};
use crate::skeleton::Skeleton;

type Rotation = UnitQuaternion<f64>;

/// The largest angle, degrees, between the head IMU's nominal forward axis and the horizontal
/// at which the heading is still taken from it; beyond it the heading is ill-conditioned.
pub const MAX_HEADING_TILT_DEG: f64 = 60.0;

/// The static pose the subject holds while calibrating.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CalibrationPose {
    /// Every joint rotation is the identity: arms out sideways, palms down, legs straight
    /// (every segment frame aligned with the body heading frame).
    #[default]
    TPose,
    /// Arms hanging down: the T-pose with each upper arm turned 90° about its x (forward)
    /// axis, `left_shoulder = Rx(−90°)`, `right_shoulder = Rx(+90°)`; palms face the thighs.
    NPose,
}

impl CalibrationPose {
    /// The pose's joint rotations `q_parent_child`, joint order.
    pub fn joint_rotations(&self, skeleton: &Skeleton) -> Result<Vec<Rotation>, CalibrationError> {
        let mut joints = vec![Rotation::identity(); skeleton.joint_count()];
        if *self == Self::NPose {
            for (joint, angle_deg) in [("left_shoulder", -90.0_f64), ("right_shoulder", 90.0)] {
                let index = skeleton
                    .joint_index(joint)
                    .ok_or(CalibrationError::PoseNeedsJoint { pose: *self, joint })?;
                joints[index] =
                    Rotation::from_axis_angle(&Vector3::x_axis(), angle_deg.to_radians());
            }
        }
        Ok(joints)
    }

    /// The pose's segment orientations in the body heading frame (`q_body_segment`), segment
    /// order; the root is the identity.
    pub fn segment_orientations(
        &self,
        skeleton: &Skeleton,
    ) -> Result<Vec<Rotation>, CalibrationError> {
        let joints = self.joint_rotations(skeleton)?;
        let mut segments = vec![Rotation::identity(); skeleton.segment_count()];
        segment_orientations_from_joints(skeleton, &Rotation::identity(), &joints, &mut segments)
            .expect("slices are sized from the skeleton");
        Ok(segments)
    }
}

/// How a calibration window is taken and judged.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CalibrationSettings {
    /// The pose held.
    pub pose: CalibrationPose,
    /// Degrees: the window is rejected when any sample of any IMU is further than this
    /// (geodesic angle) from that IMU's window mean. 5° admits fusion noise and the sway of
    /// someone standing still, and rejects a reach, a turn or a shrug.
    pub max_deviation_deg: f64,
    /// Samples (frames) each IMU needs in the window: 15 is half a second at 30 fps.
    pub min_samples: usize,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        Self {
            pose: CalibrationPose::TPose,
            max_deviation_deg: 5.0,
            min_samples: 15,
        }
    }
}

/// Why a calibration was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// A frame's slice has the wrong length.
    #[error(transparent)]
    Length(#[from] LengthMismatch),
    /// A setting is out of range.
    #[error("calibration setting `{field}` is {value}, {expected}")]
    BadSetting {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// The pose is defined by a joint this skeleton does not have.
    #[error("calibration pose {pose:?} needs joint `{joint}`, which the skeleton lacks")]
    PoseNeedsJoint {
        /// The pose.
        pose: CalibrationPose,
        /// The missing joint.
        joint: &'static str,
    },
    /// The root segment has no IMU, so the heading cannot be aligned.
    #[error("root segment `{segment}` has no IMU to align the heading to")]
    NoRootImu {
        /// The root's name.
        segment: String,
    },
    /// A reading is not a finite rotation.
    #[error("IMU {imu} (flat index): reading has a non-finite component")]
    NotFinite {
        /// The IMU.
        imu: usize,
    },
    /// An IMU has too few samples in the window.
    #[error("IMU {index_in_segment} on `{segment}` has {samples} samples, {required} needed")]
    TooFewSamples {
        /// Its segment.
        segment: String,
        /// Its index within the segment.
        index_in_segment: usize,
        /// Samples it has.
        samples: usize,
        /// Samples required.
        required: usize,
    },
    /// An IMU moved during the window.
    #[error(
        "IMU {index_in_segment} on `{segment}` moved while calibrating: a sample is \
         {deviation_deg:.2}° from the window mean, more than {threshold_deg}°"
    )]
    SensorMoved {
        /// Its segment.
        segment: String,
        /// Its index within the segment.
        index_in_segment: usize,
        /// The largest deviation from its mean, degrees.
        deviation_deg: f64,
        /// The allowed deviation, degrees.
        threshold_deg: f64,
    },
    /// A head IMU's forward axis is too steep to give a heading.
    #[error(
        "head IMU {index_in_segment}'s forward axis is {tilt_deg:.1}° from horizontal, beyond \
         {MAX_HEADING_TILT_DEG}°: the heading is undefined"
    )]
    HeadingUndefined {
        /// The head IMU.
        index_in_segment: usize,
        /// Its forward axis's angle from the horizontal, degrees.
        tilt_deg: f64,
    },
}

/// The result of a calibration: what the baseline's Eq. 2 uses, and what a recording keeps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// The pose held.
    pub pose: CalibrationPose,
    /// Heading of the body, radians: its forward axis's angle from east towards north (ENU),
    /// so the body heading frame is `q_earth_body = Rz(heading)`.
    pub heading_rad: f64,
    /// `q_segment_sensor` (`R_S^B`) of every IMU, flat IMU order, `[w, x, y, z]` when saved.
    #[serde(with = "wxyz::vec")]
    pub q_segment_sensor: Vec<Rotation>,
    /// Each IMU's mean fused orientation over the window.
    #[serde(with = "wxyz::vec")]
    pub q_earth_sensor_mean: Vec<Rotation>,
    /// Each IMU's largest deviation from its mean, degrees.
    pub max_deviation_deg: Vec<f64>,
    /// Samples each IMU contributed.
    pub samples: Vec<usize>,
}

impl Calibration {
    /// The body heading frame `q_earth_body = Rz(heading)`.
    pub fn q_earth_body(&self) -> Rotation {
        Rotation::from_axis_angle(&Vector3::z_axis(), self.heading_rad)
    }
}

/// Collects a static-pose window frame by frame and derives every IMU's `R_S^B`.
///
/// 1. Each IMU's window mean by Markley's quaternion average; the window is rejected if any
///    sample is further than `max_deviation_deg` from it.
/// 2. Heading: the body's forward axis in earth, from the root (head) IMUs through their
///    *nominal* mounts — the hat's IMU 0 is sewn in with x forward — projected on the
///    horizontal. A yaw error of the hat's mount is thus absorbed into the heading (it is not
///    observable from a static pose); tilt errors are measured.
/// 3. Each segment's earth orientation in the pose, `Rz(heading) · q_body_segment`, and each
///    IMU's `q_segment_sensor = q_earth_segment⁻¹ · q_earth_sensor_mean`.
///
/// ```
/// use mocap_kinematics::{CalibrationSettings, Calibrator, Skeleton};
///
/// let skeleton = Skeleton::default_13();
/// let mut calibrator = Calibrator::new(&skeleton, CalibrationSettings::default())?;
/// // A perfectly still subject in T-pose, facing east, sensors at their nominal mounts.
/// let frame: Vec<_> = skeleton.nominal_displacements().into_iter().map(Some).collect();
/// for _ in 0..30 {
///     calibrator.push(&frame)?;
/// }
/// let calibration = calibrator.finish()?;
/// assert!(calibration.heading_rad.abs() < 1e-12);
/// # Ok::<(), mocap_kinematics::CalibrationError>(())
/// ```
#[derive(Debug, Clone)]
pub struct Calibrator {
    settings: CalibrationSettings,
    /// Per IMU: (segment name, index within the segment), for errors.
    labels: Vec<(String, usize)>,
    /// Per IMU: its segment's orientation in the body heading frame during the pose.
    q_body_segment: Vec<Rotation>,
    /// Per root IMU (flat indices `0..n`): the body's forward axis in the sensor frame,
    /// through the nominal mount.
    root_forward_in_sensor: Vec<Vector3<f64>>,
    samples: Vec<Vec<Rotation>>,
}

impl Calibrator {
    /// A calibrator for this skeleton, validating the settings.
    pub fn new(
        skeleton: &Skeleton,
        settings: CalibrationSettings,
    ) -> Result<Self, CalibrationError> {
        if !(settings.max_deviation_deg.is_finite() && settings.max_deviation_deg > 0.0) {
            return Err(CalibrationError::BadSetting {
                field: "max_deviation_deg",
                value: settings.max_deviation_deg,
                expected: "a finite number of degrees > 0",
            });
        }
        if settings.min_samples == 0 {
            return Err(CalibrationError::BadSetting {
                field: "min_samples",
                value: 0.0,
                expected: "at least 1",
            });
        }
        let pose = settings.pose.segment_orientations(skeleton)?;
        let root = skeleton.root();
        let root_segment = &skeleton.segments()[root];
        if root_segment.imus().is_empty() {
            return Err(CalibrationError::NoRootImu {
                segment: root_segment.name().to_owned(),
            });
        }
        // q_earth_sensor = q_earth_body · q_body_root · q_root_sensor, so the body's x axis in
        // the sensor frame is (q_body_root · q_root_sensor)⁻¹ · x.
        let root_forward_in_sensor = root_segment
            .imus()
            .iter()
            .map(|slot| (pose[root] * slot.q_segment_sensor).inverse() * Vector3::x())
            .collect();
        let imus = skeleton.imu_slots();
        let (labels, q_body_segment) = imus
            .map(|r| {
                let label = (
                    skeleton.segments()[r.segment].name().to_owned(),
                    r.index_in_segment,
                );
                (label, pose[r.segment])
            })
            .unzip();
        Ok(Self {
            settings,
            labels,
            q_body_segment,
            root_forward_in_sensor,
            samples: vec![Vec::new(); skeleton.imu_count()],
        })
    }

    /// Adds one frame of fused orientations (one per IMU, `None` where a reading is missing).
    pub fn push(&mut self, q_earth_sensor: &[Option<Rotation>]) -> Result<(), CalibrationError> {
        check_len("q_earth_sensor", self.samples.len(), q_earth_sensor.len())?;
        if let Some(imu) = q_earth_sensor
            .iter()
            .position(|q| q.is_some_and(|q| q.coords.iter().any(|c| !c.is_finite())))
        {
            return Err(CalibrationError::NotFinite { imu });
        }
        for (samples, q) in self.samples.iter_mut().zip(q_earth_sensor) {
            samples.extend(q);
        }
        Ok(())
    }

    /// Samples collected so far for one IMU (flat index; 0 for an unknown one).
    pub fn sample_count(&self, imu: usize) -> usize {
        self.samples.get(imu).map_or(0, Vec::len)
    }

    /// Forgets the collected samples (to start a new window).
    pub fn clear(&mut self) {
        self.samples.iter_mut().for_each(Vec::clear);
    }

    /// Judges the window and derives the calibration.
    pub fn finish(&self) -> Result<Calibration, CalibrationError> {
        let threshold_deg = self.settings.max_deviation_deg;
        let mut q_earth_sensor_mean = Vec::with_capacity(self.samples.len());
        let mut max_deviation_deg = Vec::with_capacity(self.samples.len());
        for ((segment, index_in_segment), samples) in self.labels.iter().zip(&self.samples) {
            let too_few = || CalibrationError::TooFewSamples {
                segment: segment.clone(),
                index_in_segment: *index_in_segment,
                samples: samples.len(),
                required: self.settings.min_samples,
            };
            if samples.len() < self.settings.min_samples {
                return Err(too_few());
            }
            let mut mean = QuaternionMean::new();
            for q in samples {
                mean.add(q, 1.0).expect("weight 1 is valid");
            }
            let mean = mean.mean().ok_or_else(too_few)?;
            let deviation_deg = samples
                .iter()
                .map(|q| geodesic_angle(q, &mean).to_degrees())
                .fold(0.0, f64::max);
            if deviation_deg > threshold_deg {
                return Err(CalibrationError::SensorMoved {
                    segment: segment.clone(),
                    index_in_segment: *index_in_segment,
                    deviation_deg,
                    threshold_deg,
                });
            }
            q_earth_sensor_mean.push(mean);
            max_deviation_deg.push(deviation_deg);
        }
        let heading_rad = self.heading(&q_earth_sensor_mean)?;
        let q_earth_body = Rotation::from_axis_angle(&Vector3::z_axis(), heading_rad);
        let q_segment_sensor = q_earth_sensor_mean
            .iter()
            .zip(&self.q_body_segment)
            .map(|(q_earth_sensor, q_body_segment)| {
                (q_earth_body * q_body_segment).inverse() * q_earth_sensor
            })
            .collect();
        Ok(Calibration {
            pose: self.settings.pose,
            heading_rad,
            q_segment_sensor,
            q_earth_sensor_mean,
            max_deviation_deg,
            samples: self.samples.iter().map(Vec::len).collect(),
        })
    }

    /// The body heading from the root IMUs (flat indices `0..n`: the root is segment 0).
    fn heading(&self, q_earth_sensor_mean: &[Rotation]) -> Result<f64, CalibrationError> {
        let min_horizontal = MAX_HEADING_TILT_DEG.to_radians().cos();
        let mut forward = Vector3::zeros();
        for (index_in_segment, forward_in_sensor) in self.root_forward_in_sensor.iter().enumerate()
        {
            let f = q_earth_sensor_mean[index_in_segment] * forward_in_sensor;
            let horizontal = f.xy().norm();
            if horizontal < min_horizontal {
                return Err(CalibrationError::HeadingUndefined {
                    index_in_segment,
                    tilt_deg: f.z.atan2(horizontal).abs().to_degrees(),
                });
            }
            forward += Vector3::new(f.x, f.y, 0.0) / horizontal;
        }
        Ok(forward.y.atan2(forward.x))
    }
}

/// Calibrates from a whole window at once: [`Calibrator::push`] for each frame, then
/// [`Calibrator::finish`].
pub fn calibrate<F: AsRef<[Option<Rotation>]>>(
    skeleton: &Skeleton,
    settings: CalibrationSettings,
    frames: impl IntoIterator<Item = F>,
) -> Result<Calibration, CalibrationError> {
    let mut calibrator = Calibrator::new(skeleton, settings)?;
    for frame in frames {
        calibrator.push(frame.as_ref())?;
    }
    calibrator.finish()
}
