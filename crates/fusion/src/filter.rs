//! The filter: state, the per-sample update as named steps, and its status.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::kernel::Stepped;
use crate::madgwick::{
    ecompass, gravity_gradient, gyro_rate, integrate, magnetic_gradient, normalised_step, tilt,
    to_earth, unit, unit_and_norm,
};
use crate::robust::{
    FieldSignature, MagRejection, MagRejectionParams, RestBias, RestBiasParams, lowpass_weight,
};
use crate::{
    EarthFrame, FieldReference, Real, Sample, Settings, SettingsError, Status, UpdateError,
};

/// When a sample was taken: at a timestamp (s) or a period after the previous one (s).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Timing<T> {
    At(f64),
    After(T),
}

/// Everything a textbook filter with orientation and heading has that its next step can
/// change (the gyroscope bias stays zero, the disturbance flag false): a batch lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LaneState<T> {
    pub(crate) q: [T; 4],
    pub(crate) last_t_s: Option<f64>,
    pub(crate) since_init_s: T,
    pub(crate) samples: u64,
    pub(crate) accel_rejected: bool,
    pub(crate) mag_rejected: bool,
}

/// What [`Filter::admit`] left to the caller.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Admitted<T> {
    /// The sample is fully processed.
    Done,
    /// Run the textbook kernel from `q` over `dt` (s) with gain `beta` (rad/s), then
    /// [`Filter::finish_kernel`].
    Kernel { q: [T; 4], dt: T, beta: T },
}

/// Madgwick's gradient-descent orientation filter (Madgwick 2010 report; Madgwick,
/// Harrison, Vaidyanathan 2011), textbook or robust, in `f32` or `f64`.
///
/// The update is allocation-free. A rejected sample (see [`UpdateError`]) leaves the state
/// untouched.
#[derive(Debug, Clone)]
pub struct Filter<T: Real> {
    settings: Settings,
    beta: T,
    robust: Option<Robust<T>>,
    q_nwu_sensor: Quaternion<T>,
    initialised: bool,
    heading_initialised: bool,
    last_t_s: Option<f64>,
    since_init_s: T,
    gyro_bias: Vector3<T>,
    accel_rejected: bool,
    mag_rejected: bool,
    mag_disturbed: bool,
    samples: u64,
}

/// The robust settings in the filter's scalar type, with the detectors' state.
#[derive(Debug, Clone)]
struct Robust<T: Real> {
    /// `1 / (4 τ_gravity)`, 1/s: the plain gradient step's gain.
    gravity_gain: Option<T>,
    /// `1 / τ_heading`, 1/s.
    heading_rate: Option<T>,
    startup: Option<(T, T)>,
    zeta: T,
    accel_window: Option<(T, T)>,
    /// Earth-frame accelerometer low-pass: time constant (s) and state (m/s², NWU).
    accel_lowpass: Option<(T, Option<Vector3<T>>)>,
    rest: Option<RestBias<T>>,
    mag: Option<MagRejection<T>>,
}

impl<T: Real> Robust<T> {
    /// Gain factor on β and the heading rate at `since_init_s` after initialisation.
    #[inline(always)]
    fn gain_factor(&self, since_init_s: T) -> T {
        match self.startup {
            Some((duration, factor)) if since_init_s < duration => factor,
            _ => T::one(),
        }
    }
}

impl<T: Real> Filter<T> {
    /// A filter with validated `settings`, not yet initialised.
    pub fn new(settings: Settings) -> Result<Self, SettingsError> {
        settings.validate()?;
        Ok(Filter::with_valid(settings))
    }

    /// The filter for settings that passed [`Settings::validate`].
    fn with_valid(settings: Settings) -> Self {
        let robust = settings.robust.as_ref().map(|r| Robust {
            gravity_gain: r.gravity_time_constant_s.map(|tau| T::of(0.25 / tau)),
            heading_rate: r.heading_time_constant_s.map(|tau| T::of(1.0 / tau)),
            startup: r
                .startup
                .as_ref()
                .map(|s| (T::of(s.duration_s), T::of(s.gain_factor))),
            zeta: T::of(r.zeta_rad_per_s2),
            accel_window: r.accel_rejection.as_ref().map(|s| {
                (
                    T::of((s.gravity_m_per_s2 - s.tolerance_m_per_s2).max(0.0)),
                    T::of(s.gravity_m_per_s2 + s.tolerance_m_per_s2),
                )
            }),
            accel_lowpass: r.accel_earth_lowpass_s.map(|tau| (T::of(tau), None)),
            rest: r
                .rest_bias
                .as_ref()
                .map(|s| RestBias::new(RestBiasParams::new(s))),
            mag: r
                .mag_rejection
                .as_ref()
                .map(|s| MagRejection::new(MagRejectionParams::new(s))),
        });
        Filter {
            beta: T::of(settings.beta_rad_per_s),
            settings,
            robust,
            q_nwu_sensor: Quaternion::identity(),
            initialised: false,
            heading_initialised: false,
            last_t_s: None,
            since_init_s: T::zero(),
            gyro_bias: Vector3::zeros(),
            accel_rejected: false,
            mag_rejected: false,
            mag_disturbed: false,
            samples: 0,
        }
    }

    /// The settings this filter was built with.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Forgets everything learned: orientation, bias, references, the last timestamp.
    pub fn reset(&mut self) {
        *self = Filter::with_valid(self.settings.clone());
    }

    /// Sensor-to-`frame` orientation, `None` before initialisation.
    pub fn orientation(&self, frame: EarthFrame) -> Option<UnitQuaternion<T>> {
        self.initialised
            .then(|| frame.from_nwu(UnitQuaternion::new_unchecked(self.q_nwu_sensor)))
    }

    /// Sets the orientation (sensor to `frame`), e.g. to start from a known pose; the
    /// filter counts as initialised, heading included.
    pub fn set_orientation(&mut self, frame: EarthFrame, q_frame_sensor: UnitQuaternion<T>) {
        self.q_nwu_sensor = frame.to_nwu(q_frame_sensor).into_inner();
        self.initialised = true;
        self.heading_initialised = true;
    }

    /// The state a status page needs.
    pub fn status(&self) -> Status {
        let robust = self.robust.as_ref();
        Status {
            initialised: self.initialised,
            heading_initialised: self.heading_initialised,
            resting: robust
                .and_then(|r| r.rest.as_ref())
                .is_some_and(|rest| rest.resting),
            accel_rejected: self.accel_rejected,
            mag_rejected: self.mag_rejected,
            mag_disturbed: self.mag_disturbed,
            gyro_bias_rad_per_s: [
                self.gyro_bias.x.to_f64(),
                self.gyro_bias.y.to_f64(),
                self.gyro_bias.z.to_f64(),
            ],
            mag_reference: robust
                .and_then(|r| r.mag.as_ref())
                .and_then(|m| m.reference)
                .map(|f| FieldReference {
                    magnitude_ut: f.norm.to_f64(),
                    dip_rad: f.dip.to_f64(),
                }),
            samples: self.samples,
        }
    }

    /// Feeds the sample taken at `t_s` (seconds, any epoch, strictly increasing); the
    /// sample period is the difference to the previous accepted sample, so jitter is
    /// handled exactly. The first sample initialises the orientation with an e-compass.
    #[inline]
    pub fn update(&mut self, t_s: f64, sample: &Sample<T>) -> Result<(), UpdateError> {
        self.update_timed(Timing::At(t_s), sample)
    }

    /// Feeds a sample taken `dt_s` seconds after the previous one (for sources without
    /// timestamps). The first sample initialises the orientation.
    #[inline]
    pub fn update_with_period(&mut self, dt_s: T, sample: &Sample<T>) -> Result<(), UpdateError> {
        self.update_timed(Timing::After(dt_s), sample)
    }

    /// [`Filter::update`] or [`Filter::update_with_period`], by `timing`. A textbook
    /// filter's whole update is compiled again for the instruction sets that shorten it,
    /// the kernel inlined into it, and the CPU picks one; the operations, and so the
    /// results, are the same in every copy (no instruction set changes an IEEE operation's
    /// rounding, and Rust never fuses a product into a sum on its own):
    /// - AVX-512VL: its 32 vector registers hold what 16 spill to the stack (the `f32`
    ///   copy touches the stack 9 times, the AVX copy 52), on the chain from one
    ///   orientation to the next (`f32` 49–51 → 46–48 ns, `f64` 78–80 → 64 ns per update on
    ///   a loaded Zen 5, the `update_loop` example);
    /// - else AVX, for `f32` only ([`crate::lane::Scalar::AVX_UPDATE`]): its three-operand
    ///   encodings spare SSE's register copies and the call that a separately compiled AVX
    ///   kernel cost (62 → 46 ns per update).
    ///
    /// The robust update gains nothing from either (76 ns on that Zen 5 both ways) and
    /// stays as compiled.
    #[inline]
    pub(crate) fn update_timed(
        &mut self,
        timing: Timing<T>,
        sample: &Sample<T>,
    ) -> Result<(), UpdateError> {
        #[cfg(target_arch = "x86_64")]
        if self.robust.is_none() {
            if std::arch::is_x86_feature_detected!("avx512vl") {
                // SAFETY: the CPU has AVX-512VL, and so AVX-512F (checked just above).
                return unsafe { self.update_timed_avx512(timing, sample) };
            }
            if T::AVX_UPDATE && std::arch::is_x86_feature_detected!("avx") {
                // SAFETY: the CPU has AVX (checked just above).
                return unsafe { self.update_timed_avx(timing, sample) };
            }
        }
        self.update_timed_here(timing, sample)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl")]
    fn update_timed_avx512(
        &mut self,
        timing: Timing<T>,
        sample: &Sample<T>,
    ) -> Result<(), UpdateError> {
        self.update_timed_here(timing, sample)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn update_timed_avx(
        &mut self,
        timing: Timing<T>,
        sample: &Sample<T>,
    ) -> Result<(), UpdateError> {
        self.update_timed_here(timing, sample)
    }

    #[inline(always)]
    fn update_timed_here(
        &mut self,
        timing: Timing<T>,
        sample: &Sample<T>,
    ) -> Result<(), UpdateError> {
        let admitted = self.admit(timing, sample)?;
        self.run_admitted(admitted, sample);
        Ok(())
    }

    /// Validates `sample` and its time and books it, as [`Filter::update`] and
    /// [`Filter::update_with_period`] specify. Every step but the textbook one is run here;
    /// that one is left to the caller ([`Admitted::Kernel`]), who runs the kernel, alone or
    /// in a batch lane, and hands the result to [`Filter::finish_kernel`].
    #[inline(always)]
    pub(crate) fn admit(
        &mut self,
        timing: Timing<T>,
        sample: &Sample<T>,
    ) -> Result<Admitted<T>, UpdateError> {
        check_gyro(sample)?;
        let dt = match timing {
            Timing::At(t_s) => {
                if !t_s.is_finite() {
                    return Err(UpdateError::NonFiniteTime { t_s });
                }
                let previous = self.last_t_s;
                match previous {
                    Some(previous_t_s) if t_s > previous_t_s => {
                        self.last_t_s = Some(t_s);
                        T::of(t_s - previous_t_s)
                    }
                    Some(previous_t_s) => {
                        return Err(UpdateError::NonIncreasingTime { t_s, previous_t_s });
                    }
                    None => {
                        self.last_t_s = Some(t_s);
                        self.initialise(sample);
                        return Ok(Admitted::Done);
                    }
                }
            }
            Timing::After(dt_s) => {
                if !(dt_s > T::zero() && dt_s.is_finite()) {
                    return Err(UpdateError::InvalidPeriod {
                        dt_s: dt_s.to_f64(),
                    });
                }
                self.last_t_s = self.last_t_s.map(|t| t + dt_s.to_f64());
                dt_s
            }
        };
        if self.initialised && self.heading_initialised && self.robust.is_none() {
            // The textbook step, once orientation and heading exist (the gyroscope bias
            // stays zero without the robust parts, so the raw rate is used).
            self.samples += 1;
            self.since_init_s += dt;
            self.mag_disturbed = false;
            return Ok(Admitted::Kernel {
                q: self.q_array(),
                dt,
                beta: self.beta,
            });
        }
        self.step(dt, sample);
        Ok(Admitted::Done)
    }

    #[inline(always)]
    fn run_admitted(&mut self, admitted: Admitted<T>, sample: &Sample<T>) {
        if let Admitted::Kernel { q, dt, beta } = admitted {
            let v = |v: &Vector3<T>| [v.x, v.y, v.z];
            let mag = sample.mag_ut.as_ref().map_or([T::zero(); 3], v);
            let stepped = T::textbook_marg_one(
                q,
                v(&sample.gyro_rad_per_s),
                v(&sample.accel_m_per_s2),
                mag,
                dt,
                beta,
            );
            self.finish_kernel(stepped);
        }
    }

    /// The state of a textbook filter whose orientation and heading exist, for a batch
    /// lane; `None` for any other filter.
    pub(crate) fn lane_state(&self) -> Option<LaneState<T>> {
        (self.robust.is_none() && self.initialised && self.heading_initialised).then(|| LaneState {
            q: self.q_array(),
            last_t_s: self.last_t_s,
            since_init_s: self.since_init_s,
            samples: self.samples,
            accel_rejected: self.accel_rejected,
            mag_rejected: self.mag_rejected,
        })
    }

    /// The filter a batch lane holds (`settings` are textbook and valid).
    pub(crate) fn from_lane_state(settings: Settings, lane: &LaneState<T>) -> Self {
        let [w, x, y, z] = lane.q;
        Filter {
            q_nwu_sensor: Quaternion::new(w, x, y, z),
            initialised: true,
            heading_initialised: true,
            last_t_s: lane.last_t_s,
            since_init_s: lane.since_init_s,
            accel_rejected: lane.accel_rejected,
            mag_rejected: lane.mag_rejected,
            samples: lane.samples,
            ..Filter::with_valid(settings)
        }
    }

    /// `q_nwu_sensor` as `[w, x, y, z]`.
    #[inline(always)]
    fn q_array(&self) -> [T; 4] {
        let q = &self.q_nwu_sensor;
        [q.w, q.i, q.j, q.k]
    }

    /// Takes the textbook kernel's result for a sample [`Filter::admit`] passed on.
    #[inline(always)]
    pub(crate) fn finish_kernel(&mut self, stepped: Stepped<T>) {
        let [w, x, y, z] = stepped.q;
        self.q_nwu_sensor = Quaternion::new(w, x, y, z);
        self.accel_rejected = !stepped.accel_used;
        self.mag_rejected = !stepped.mag_used;
    }

    /// E-compass start (TRIAD from accelerometer and magnetometer), tilt only without a
    /// usable field; nothing while the accelerometer is unusable.
    fn initialise(&mut self, sample: &Sample<T>) {
        self.samples += 1;
        let accel = &sample.accel_m_per_s2;
        let start = match sample.mag_ut.as_ref().and_then(|mag| ecompass(accel, mag)) {
            Some(q) => {
                self.heading_initialised = true;
                Some(q)
            }
            None => tilt(accel),
        };
        self.accel_rejected = start.is_none();
        self.mag_rejected = !self.heading_initialised;
        if let Some(q_nwu_sensor) = start {
            self.q_nwu_sensor = q_nwu_sensor.into_inner();
            self.initialised = true;
            self.since_init_s = T::zero();
        }
    }

    /// One filter step of length `dt` (seconds), as named stages.
    #[inline]
    fn step(&mut self, dt: T, sample: &Sample<T>) {
        if !self.initialised {
            return self.initialise(sample);
        }
        self.samples += 1;
        self.since_init_s += dt;
        let gyro = &sample.gyro_rad_per_s;
        let accel = &sample.accel_m_per_s2;

        // 1. Gyroscope bias: rest detector (robust mode).
        if let Some(rest) = self.robust.as_mut().and_then(|r| r.rest.as_mut()) {
            rest.update(gyro, accel, dt, &mut self.gyro_bias);
        }
        // 2. Rate of change from the bias-corrected gyroscope (report eq. 12).
        let mut rate = gyro_rate(&self.q_nwu_sensor, &(gyro - self.gyro_bias));
        // 3. Which corrections this sample may apply.
        let accel_unit = self.usable_accel(accel, dt);
        self.mag_disturbed = false;
        let mag = sample
            .mag_ut
            .as_ref()
            .and_then(|mag| self.usable_mag(mag, dt));
        self.accel_rejected = accel_unit.is_none();
        self.mag_rejected = mag.is_none();
        // 4. Gradient-descent correction (report eq. 42–44).
        let gain = self
            .robust
            .as_ref()
            .map_or(T::one(), |r| r.gain_factor(self.since_init_s));
        let heading_rate = self.robust.as_ref().and_then(|r| r.heading_rate);
        let mut gradient = accel_unit.map(|a| gravity_gradient(&self.q_nwu_sensor, &a));
        if let (None, Some((mag_unit, field_earth))) = (heading_rate, &mag) {
            let magnetic = magnetic_gradient(&self.q_nwu_sensor, mag_unit, field_earth);
            gradient = Some(gradient.map_or(magnetic, |g| g + magnetic));
        }
        let gravity_gain = self.robust.as_ref().and_then(|r| r.gravity_gain);
        if let (Some(gravity_gain), Some(gradient)) = (gravity_gain, &gradient) {
            // Plain descent (heading-only mode: the gradient is gravity's alone).
            rate -= gradient * (gravity_gain * gain);
            let zeta_on = self.robust.as_ref().is_some_and(|r| r.zeta > T::zero());
            if zeta_on && let Some(direction) = normalised_step(gradient) {
                self.estimate_bias_with_zeta(&direction, dt);
            }
        } else if let Some(step) = gradient.as_ref().and_then(normalised_step) {
            rate -= step * (self.beta * gain);
            self.estimate_bias_with_zeta(&step, dt);
        }
        // 5. Heading-only magnetometer correction (robust mode): a rotation about earth-up.
        if let (Some(heading_rate), Some((_, field_earth))) = (heading_rate, &mag) {
            let heading_error = field_earth.y.polar_angle(field_earth.x);
            let omega_up = -heading_rate * gain * heading_error;
            rate += earth_up_rate(&self.q_nwu_sensor, omega_up);
        }
        // 6. Integrate and renormalise (report eq. 43).
        integrate(&mut self.q_nwu_sensor, &rate, dt);
    }

    /// The unit accelerometer direction, unless degenerate or (robust mode) outside the
    /// gravity window.
    #[inline(always)]
    fn usable_accel(&mut self, accel: &Vector3<T>, dt: T) -> Option<Vector3<T>> {
        let unit_accel = unit(accel)?;
        if let Some((low, high)) = self.robust.as_ref().and_then(|r| r.accel_window) {
            let norm_sq = accel.norm_squared();
            if norm_sq < low * low || norm_sq > high * high {
                return None;
            }
        }
        let q = self.q_nwu_sensor;
        // During start-up the correction is faster, and so must the low-pass be: a slow
        // low-pass inside a fast correction loop makes a wrong start ring for seconds.
        let factor = self
            .robust
            .as_ref()
            .map_or(T::one(), |r| r.gain_factor(self.since_init_s));
        if let Some((tau, state)) = self.robust.as_mut().and_then(|r| r.accel_lowpass.as_mut()) {
            let accel_earth = to_earth(&q, accel);
            let filtered = match state {
                Some(filtered) => {
                    *filtered + (accel_earth - *filtered) * lowpass_weight(dt, *tau / factor)
                }
                None => accel_earth,
            };
            *state = Some(filtered);
            return unit(&to_earth(&q.conjugate(), &filtered));
        }
        Some(unit_accel)
    }

    /// The unit field and its earth-frame direction, unless degenerate or (robust mode)
    /// disturbed. Sets the heading outright the first time a field is usable after a
    /// tilt-only start.
    #[inline(always)]
    fn usable_mag(&mut self, mag: &Vector3<T>, dt: T) -> Option<(Vector3<T>, Vector3<T>)> {
        let (mag_unit, norm) = unit_and_norm(mag)?;
        let field_earth = to_earth(&self.q_nwu_sensor, &mag_unit);
        if !self.heading_initialised {
            let heading_error = field_earth.y.polar_angle(field_earth.x);
            let q_turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -heading_error);
            self.q_nwu_sensor =
                (q_turn * UnitQuaternion::new_unchecked(self.q_nwu_sensor)).into_inner();
            self.heading_initialised = true;
            return Some((mag_unit, to_earth(&self.q_nwu_sensor, &mag_unit)));
        }
        if let Some(rejection) = self.robust.as_mut().and_then(|r| r.mag.as_mut())
            && !rejection.accept(FieldSignature::new(norm, &field_earth), dt)
        {
            self.mag_disturbed = true;
            return None;
        }
        Some((mag_unit, field_earth))
    }

    /// Madgwick's gyroscope drift compensation (report eq. 47–49):
    /// `ω_b += ζ · 2 q* ⊗ ∇f̂ · Δt`.
    #[inline(always)]
    fn estimate_bias_with_zeta(&mut self, step: &Quaternion<T>, dt: T) {
        let Some(zeta) = self
            .robust
            .as_ref()
            .map(|r| r.zeta)
            .filter(|z| *z > T::zero())
        else {
            return;
        };
        let error = (self.q_nwu_sensor.conjugate() * step) * T::of(2.0);
        self.gyro_bias += error.imag() * (zeta * dt);
    }
}

/// `½ [0, 0, 0, ω_up] ⊗ q`: the rate of change of `q_nwu_sensor` for a rotation about
/// earth-up at `omega_up` rad/s.
#[inline(always)]
fn earth_up_rate<T: Real>(q: &Quaternion<T>, omega_up: T) -> Quaternion<T> {
    let c = omega_up * T::of(0.5);
    Quaternion::new(-c * q.k, -c * q.j, c * q.i, c * q.w)
}

pub(crate) fn check_gyro<T: Real>(sample: &Sample<T>) -> Result<(), UpdateError> {
    let gyro = &sample.gyro_rad_per_s;
    // `0·g` is (±)zero exactly when `g` is finite (NaN otherwise): one test for all three.
    let zero = T::zero();
    if gyro.x * zero + gyro.y * zero + gyro.z * zero == zero {
        Ok(())
    } else {
        Err(UpdateError::NonFiniteGyro {
            gyro_rad_per_s: [gyro.x.to_f64(), gyro.y.to_f64(), gyro.z.to_f64()],
        })
    }
}

#[cfg(test)]
mod tests {
    use std::fs::File;
    use std::io::BufReader;

    use super::*;
    use crate::DEFAULT_MADGWICK_BETA;
    use crate::broad::{BroadRow, parse_broad};

    /// Every compiled copy of the textbook update is the same arithmetic: on the committed
    /// BROAD slice (rest and fast rotation), the copy this CPU is dispatched to (AVX-512VL
    /// for `f32` and `f64`, else AVX for `f32`) and the copy compiled for the x86-64
    /// baseline give the same orientation bit for bit after every sample. (The robust
    /// update has only the baseline copy; on a CPU without AVX-512VL the `f64` check
    /// compares that copy with itself.)
    #[test]
    fn every_compiled_copy_of_the_update_gives_the_same_bits() {
        let path =
            mocap_testdata::fixture("broad/06_undisturbed_fast_rotation_A_rows10000-12999.csv");
        let rows = parse_broad(BufReader::new(File::open(&path).unwrap())).unwrap();
        same_bits::<f32>(&rows);
        same_bits::<f64>(&rows);
    }

    fn same_bits<T: Real>(rows: &[BroadRow]) {
        let settings = Settings::madgwick(DEFAULT_MADGWICK_BETA);
        let mut dispatched = Filter::<T>::new(settings.clone()).unwrap();
        let mut baseline = Filter::<T>::new(settings).unwrap();
        for (k, row) in rows.iter().enumerate() {
            let sample = row.sample::<T>();
            dispatched.update(row.t_s, &sample).unwrap();
            baseline
                .update_timed_here(Timing::At(row.t_s), &sample)
                .unwrap();
            let bits = |f: &Filter<T>| f.q_array().map(|v| v.to_f64().to_bits());
            assert_eq!(bits(&dispatched), bits(&baseline), "sample {k}");
        }
    }
}
