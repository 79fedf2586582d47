//! Captured motion: a BVH clip retargeted onto the skeleton (crate `mocap-bvh`, through a
//! rig mapping), smoothed, and played after the calibration prologue.
//!
//! Recorded motion is sampled (60 fps for the CMU clips) and carries marker noise, so it is
//! not differentiated as finely as procedural motion: each segment's orientation and the
//! pelvis path are smoothed with a Gaussian of one frame's standard deviation, read back
//! as a C² cubic B-spline, and the sensor model differentiates over a whole frame
//! (a smoothed finite difference, like TransPose's n-frame differences). Playback starts
//! from rest after the blend out of the T-pose and speeds up smoothly (no jolt).

use mocap_bvh::{RetargetedClip, Segment};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rand::RngExt;

use super::{BodyPose, CALIBRATION_EXIT_S, CALIBRATION_HOLD_S, MotionSource, Posture};
use crate::signal::{Sampled, min_jerk};
use crate::{Subject, seed};

/// Why a clip cannot drive the simulator.
#[derive(Debug, thiserror::Error)]
pub enum BvhClipError {
    /// The clip does not map a segment the skeleton needs.
    #[error("the clip maps no `{0}` segment, which the skeleton needs")]
    MissingSegment(&'static str),
    /// The clip is too short to use.
    #[error("the clip has {0} frames; at least 4 are needed")]
    TooShort(usize),
}

/// A retargeted BVH clip as a motion source.
pub struct BvhMotion {
    /// Per segment, the four quaternion components (w, x, y, z), smoothed.
    rotations: Vec<[Sampled; 4]>,
    pelvis: [Sampled; 3],
    heading: UnitQuaternion<f64>,
    frame_time: f64,
    clip_duration: f64,
    segments: usize,
}

impl BvhMotion {
    /// Play `clip` (at most `max_seconds` of it) for `subject`, with a random heading drawn
    /// from `seed`; `segments` is 13 or 15.
    pub fn new(
        clip: &RetargetedClip,
        subject: &Subject,
        segments: usize,
        max_seconds: Option<f64>,
        seed: u64,
    ) -> Result<Self, BvhClipError> {
        let frames = clip.frame_count();
        if frames < 4 {
            return Err(BvhClipError::TooShort(frames));
        }
        let mut rng = seed::stream(seed, "motion", 0);
        let heading = UnitQuaternion::from_axis_angle(
            &Vector3::z_axis(),
            rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
        );
        let frame_time = clip.frame_time_s();
        let mut rotations = Vec::with_capacity(segments);
        for index in 0..segments {
            let segment = Segment::from_index(index).expect("13 or 15 segments");
            let slot = clip
                .slot(segment)
                .ok_or(BvhClipError::MissingSegment(segment.name()))?;
            let mut components: [Vec<f64>; 4] = Default::default();
            for frame in clip.frames() {
                let q = frame.q_world_segment[slot].into_inner();
                for (k, value) in [q.w, q.i, q.j, q.k].into_iter().enumerate() {
                    components[k].push(value);
                }
            }
            rotations.push(components.map(|c| Sampled::new(frame_time, gaussian_smooth(&c, 1.0))));
        }
        let pelvis_slot = clip
            .slot(Segment::Pelvis)
            .ok_or(BvhClipError::MissingSegment("pelvis"))?;
        // The CMU subjects are adults of about 1.75 m: scale the path to this subject.
        let scale = subject.height_m / 1.75;
        let path: Vec<Vector3<f64>> = clip
            .frames()
            .iter()
            .map(|f| f.joint_position_m[pelvis_slot] * scale)
            .collect();
        let mut heights: Vec<f64> = path.iter().map(|p| p.z).collect();
        heights.sort_by(f64::total_cmp);
        let standing = heights[heights.len() / 2];
        let pelvis = [0, 1, 2].map(|k| {
            let values: Vec<f64> = path
                .iter()
                .map(|p| {
                    if k == 2 {
                        p.z - standing
                    } else {
                        p[k] - path[0][k]
                    }
                })
                .collect();
            Sampled::new(frame_time, gaussian_smooth(&values, 1.0))
        });
        let full = clip.duration_s();
        Ok(Self {
            rotations,
            pelvis,
            heading,
            frame_time,
            clip_duration: max_seconds.map_or(full, |s| s.min(full)),
            segments,
        })
    }

    fn clip_pose(&self, t: f64, out: &mut BodyPose) {
        for (q_out, components) in out.q_earth_segment.iter_mut().zip(&self.rotations) {
            let q = Quaternion::new(
                components[0].at(t),
                components[1].at(t),
                components[2].at(t),
                components[3].at(t),
            );
            *q_out = self.heading * UnitQuaternion::new_normalize(q);
        }
        let p = Vector3::new(
            self.pelvis[0].at(t),
            self.pelvis[1].at(t),
            self.pelvis[2].at(t),
        );
        out.pelvis_position = self.heading * p;
    }
}

impl MotionSource for BvhMotion {
    fn duration(&self) -> f64 {
        CALIBRATION_HOLD_S + CALIBRATION_EXIT_S + self.clip_duration
    }

    fn sample(&self, t: f64, out: &mut BodyPose) {
        let start = CALIBRATION_HOLD_S + CALIBRATION_EXIT_S;
        self.clip_pose(clip_time(t - start).clamp(0.0, self.clip_duration), out);
        if t < start {
            // The calibration T-pose, facing where the clip starts, then a blend into it.
            let mut t_pose = Posture::t_pose();
            let first_heading = {
                let x = out.q_earth_segment[crate::body::segment::PELVIS] * Vector3::x();
                x.y.atan2(x.x)
            };
            t_pose.set(super::Dof::Heading, first_heading);
            let mut held = vec![UnitQuaternion::identity(); self.segments];
            t_pose.orientations(self.segments, &mut held);
            let u = min_jerk((t - CALIBRATION_HOLD_S) / CALIBRATION_EXIT_S);
            for (q, rest) in out.q_earth_segment.iter_mut().zip(&held) {
                *q = rest.slerp(q, u);
            }
            out.pelvis_position *= u;
        }
    }

    fn differentiation_step(&self) -> f64 {
        self.frame_time
    }
}

/// Seconds over which playback speeds up from a standstill to the clip's own rate.
const PLAYBACK_RAMP_S: f64 = 1.0;

/// Clip time `since` seconds after playback starts: the clip starts from rest (where the
/// blend from the T-pose left it) and reaches its own rate after [`PLAYBACK_RAMP_S`] with a
/// continuous speed, `R·u²(2 − u)` for `u = since/R`, instead of jumping to full speed.
fn clip_time(since: f64) -> f64 {
    if since <= 0.0 {
        return 0.0;
    }
    if since >= PLAYBACK_RAMP_S {
        return since;
    }
    let u = since / PLAYBACK_RAMP_S;
    PLAYBACK_RAMP_S * u * u * (2.0 - u)
}

/// Gaussian smoothing with a standard deviation of `sigma` samples, edges clamped.
fn gaussian_smooth(values: &[f64], sigma: f64) -> Vec<f64> {
    let radius = (3.0 * sigma).ceil() as isize;
    let weights: Vec<f64> = (-radius..=radius)
        .map(|k| (-(k as f64).powi(2) / (2.0 * sigma * sigma)).exp())
        .collect();
    let total: f64 = weights.iter().sum();
    let last = values.len() as isize - 1;
    (0..values.len() as isize)
        .map(|i| {
            (-radius..=radius)
                .zip(&weights)
                .map(|(k, w)| w * values[(i + k).clamp(0, last) as usize])
                .sum::<f64>()
                / total
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn playback_speeds_up_smoothly() {
        let h = 1e-6;
        let speed = |t: f64| (clip_time(t + h) - clip_time(t - h)) / (2.0 * h);
        assert!(speed(h).abs() < 1e-5, "starts from rest");
        assert!(
            (speed(PLAYBACK_RAMP_S) - 1.0).abs() < 1e-5,
            "reaches the clip's rate"
        );
        assert!(
            (clip_time(PLAYBACK_RAMP_S) - PLAYBACK_RAMP_S).abs() < 1e-12,
            "continuous"
        );
        assert!((clip_time(5.0) - 5.0).abs() < 1e-12);
    }
}
