//! Walking with turns: a periodic gait (hip, knee and ankle profiles after Winter's normative
//! gait data, counter-swinging arms, pelvis rotation and obliquity, vertical bob) along a
//! path of straight stretches and 180° turns, its amplitude following the walking speed.

use rand::RngExt;
use std::f64::consts::{PI, TAU};

use super::posture::{Dof, Posture, Side, arm, leg};
use super::{BodyPose, CALIBRATION_EXIT_S, CALIBRATION_HOLD_S, MotionSource};
use crate::signal::{RandomSignal, Sampled, min_jerk};
use crate::{Subject, seed};

const DEG: f64 = PI / 180.0;
const GRID_S: f64 = 0.01;

/// Walking back and forth with turns.
pub struct WalkingMotion {
    /// Gait phase (cycles) over time.
    phase: Sampled,
    /// Walking speed relative to the subject's comfortable speed, 0–1.
    intensity: Sampled,
    heading: Sampled,
    east: Sampled,
    north: Sampled,
    start_heading: f64,
    arm_swing: f64,
    elbow: f64,
    amplitude: f64,
    right_amplitude: f64,
    sway: Vec<RandomSignal>,
    segments: usize,
    duration: f64,
}

impl WalkingMotion {
    /// Walk for `seconds` after the calibration prologue.
    pub fn new(subject: &Subject, seconds: f64, segments: usize, seed: u64) -> Self {
        let mut rng = seed::stream(seed, "motion", 0);
        let start_heading = rng.random_range(-PI..PI);
        // Comfortable speed grows with leg length (about 0.75 statures per second).
        let speed = (0.72 * subject.height_m * subject.speed.sqrt()).clamp(0.9, 1.7);
        let cadence = 0.92 * (subject.speed).sqrt() * (1.75 / subject.height_m).sqrt();
        let walk_start = CALIBRATION_HOLD_S + CALIBRATION_EXIT_S;
        let duration = CALIBRATION_HOLD_S + seconds;
        let n = (duration / GRID_S).ceil() as usize + 2;

        // Plan: straight stretches of 4–7 m, then a 180° turn (left or right) of 2–3 s.
        let mut intensity = Vec::with_capacity(n);
        let mut heading = Vec::with_capacity(n);
        let mut phase = Vec::with_capacity(n);
        let mut east = Vec::with_capacity(n);
        let mut north = Vec::with_capacity(n);
        let (mut h, mut x, mut y, mut cycles) = (start_heading, 0.0, 0.0, 0.0);
        let mut stretch_left = rng.random_range(4.0..7.0);
        let mut turn: Option<(f64, f64, f64, f64)> = None; // (start, length, from, to)
        for i in 0..n {
            let t = i as f64 * GRID_S;
            let mut g = ((t - walk_start) / 1.5).clamp(0.0, 1.0);
            g = min_jerk(g);
            if let Some((start, length, from, to)) = turn {
                let u = (t - start) / length;
                if u >= 1.0 {
                    h = to;
                    turn = None;
                    stretch_left = rng.random_range(4.0..7.0);
                } else {
                    h = from + (to - from) * min_jerk(u);
                    // Slow down through the turn (sin², so the speed changes smoothly).
                    g *= 1.0 - 0.6 * (PI * u).sin().powi(2);
                }
            } else if t > walk_start && stretch_left <= 0.0 {
                let direction = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                turn = Some((t, rng.random_range(2.0..3.0), h, h + direction * PI));
            }
            intensity.push(g);
            heading.push(h);
            phase.push(cycles);
            east.push(x);
            north.push(y);
            let v = speed * g;
            x += v * h.cos() * GRID_S;
            y += v * h.sin() * GRID_S;
            if turn.is_none() {
                stretch_left -= v * GRID_S;
            }
            cycles += cadence * g.max(0.0).sqrt() * GRID_S;
        }
        let mut sway_rng = seed::stream(seed, "sway", 0);
        let sway = (0..super::DOF_COUNT)
            .map(|i| {
                let sigma = if i < Dof::Heading as usize {
                    0.003
                } else {
                    0.4 * DEG
                };
                RandomSignal::new(&mut sway_rng, sigma, 1.5, duration + 2.0)
            })
            .collect();
        Self {
            phase: Sampled::new(GRID_S, phase),
            intensity: Sampled::new(GRID_S, intensity),
            heading: Sampled::new(GRID_S, heading),
            east: Sampled::new(GRID_S, east),
            north: Sampled::new(GRID_S, north),
            start_heading,
            arm_swing: rng.random_range(15.0..28.0) * DEG,
            elbow: rng.random_range(12.0..30.0) * DEG,
            amplitude: subject.amplitude,
            right_amplitude: subject.right_amplitude,
            sway,
            segments,
            duration,
        }
    }

    fn posture(&self, t: f64) -> Posture {
        let mut p = Posture::t_pose();
        p.set(Dof::Heading, self.start_heading);
        if t > CALIBRATION_HOLD_S {
            // Out of the T-pose into standing: the arms come down.
            let u = min_jerk((t - CALIBRATION_HOLD_S) / CALIBRATION_EXIT_S);
            for side in Side::BOTH {
                p.0[side.arm(arm::ELEVATION)] = (1.0 - u) * std::f64::consts::FRAC_PI_2;
                p.0[side.arm(arm::PLANE)] = u * std::f64::consts::FRAC_PI_2;
                p.0[side.arm(arm::ELBOW)] = u * self.elbow;
            }
        }
        let g = self.intensity.at(t).clamp(0.0, 1.0);
        let phase = self.phase.at(t);
        p.set(
            Dof::Heading,
            self.heading.at(t) - g * 4.0 * DEG * (TAU * phase).cos(),
        );
        p.set(Dof::PositionX, self.east.at(t));
        p.set(Dof::PositionY, self.north.at(t));
        p.set(
            Dof::PositionZ,
            g * (-0.015 - 0.02 * (2.0 * TAU * phase).cos()),
        );
        p.set(
            Dof::PelvisPitch,
            g * (3.0 + 2.0 * (2.0 * TAU * phase).cos()) * DEG,
        );
        p.set(Dof::PelvisRoll, g * 3.0 * DEG * (TAU * phase).sin());
        // The trunk counter-rotates so that the chest and head stay steadier than the pelvis.
        p.set(Dof::LumbarTwist, g * 6.0 * DEG * (TAU * phase).cos());
        p.set(Dof::LumbarFlexion, g * 4.0 * DEG);
        p.set(Dof::NeckTwist, -g * 2.0 * DEG * (TAU * phase).cos());
        for side in Side::BOTH {
            let leg_phase = match side {
                Side::Left => phase,
                Side::Right => phase + 0.5,
            };
            let amp = g * match side {
                Side::Left => self.amplitude,
                Side::Right => self.amplitude * self.right_amplitude,
            };
            let f = leg_phase.rem_euclid(1.0);
            p.0[side.leg(leg::HIP_FLEXION)] = amp * (8.0 + 20.0 * (TAU * f).cos()) * DEG;
            p.0[side.leg(leg::HIP_ABDUCTION)] = amp * 3.0 * DEG * (TAU * f).sin();
            p.0[side.leg(leg::KNEE)] =
                amp * (4.0 + 14.0 * bump(f, 0.13, 0.07) + 56.0 * bump(f, 0.72, 0.11)) * DEG;
            p.0[side.leg(leg::ANKLE)] =
                amp * (16.0 * bump(f, 0.62, 0.06) - 8.0 * bump(f, 0.4, 0.12)) * DEG;
            // Arms swing against the leg of the same side.
            let swing = -amp * self.arm_swing * (TAU * f).cos();
            p.0[side.arm(arm::ELEVATION)] += swing;
            p.0[side.arm(arm::ELBOW)] += g * 10.0 * DEG * (0.5 - 0.5 * (TAU * f).cos());
        }
        for (value, signal) in p.0.iter_mut().zip(&self.sway) {
            *value += signal.at(t);
        }
        p
    }
}

/// A periodic bump of width `w` (cycles) centred at phase `c`.
fn bump(phase: f64, c: f64, w: f64) -> f64 {
    let d = (phase - c + 0.5).rem_euclid(1.0) - 0.5;
    (-(d / w).powi(2)).exp()
}

impl MotionSource for WalkingMotion {
    fn duration(&self) -> f64 {
        self.duration
    }

    fn sample(&self, t: f64, out: &mut BodyPose) {
        let posture = self.posture(t.clamp(0.0, self.duration));
        posture.orientations(self.segments, &mut out.q_earth_segment);
        out.pelvis_position = posture.pelvis_offset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::segment;

    #[test]
    fn walks_forward_and_turns() {
        let subject = Subject::generate(5, 1);
        let motion = WalkingMotion::new(&subject, 40.0, 13, 2);
        let mut pose = BodyPose::identity(13);
        let mut travelled = 0.0;
        let mut prev = None;
        let mut forward_motion = 0.0;
        let mut headings = vec![];
        for i in 0..4000 {
            let t = i as f64 * 0.01;
            motion.sample(t, &mut pose);
            let p = pose.pelvis_position;
            let facing = pose.q_earth_segment[segment::PELVIS] * nalgebra::Vector3::x();
            if let Some(q) = prev {
                let step: nalgebra::Vector3<f64> = p - q;
                travelled += step.xy().norm();
                forward_motion += step.xy().dot(&facing.xy());
            }
            headings.push(facing.y.atan2(facing.x));
            prev = Some(p);
        }
        assert!(travelled > 25.0, "walked {travelled} m in 40 s");
        // Walking is forwards: almost all the travel is along the facing direction.
        assert!(
            forward_motion > 0.9 * travelled,
            "{forward_motion} of {travelled}"
        );
        let spread = headings
            .iter()
            .map(|h| (h - headings[0]).cos())
            .fold(1.0, f64::min);
        assert!(spread < -0.9, "it turned around");
    }
}
