//! Smooth time signals used by the motion generators and the garment model: minimum-jerk
//! transitions, keyframe tracks, and band-limited random processes sampled on a grid.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// Minimum-jerk blend `s(u) = 10u³ − 15u⁴ + 6u⁵` for `u ∈ [0, 1]` (Flash & Hogan 1985):
/// the profile of human point-to-point reaching, zero velocity and acceleration at both ends.
pub fn min_jerk(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
}

/// A track of keyframes `(time s, value)` joined by minimum-jerk segments, so every value
/// and its first two derivatives are continuous. Before the first and after the last key
/// the value holds.
#[derive(Debug, Clone, Default)]
pub struct Track {
    keys: Vec<(f64, f64)>,
}

impl Track {
    /// A track that holds `value` from time zero.
    pub fn new(value: f64) -> Self {
        Self {
            keys: vec![(0.0, value)],
        }
    }

    /// Move to `value` over `duration` seconds after the last key.
    pub fn to(&mut self, duration: f64, value: f64) -> &mut Self {
        let (t, _) = *self.keys.last().expect("a track has a key");
        self.keys.push((t + duration.max(1e-3), value));
        self
    }

    /// Hold the last value for `duration` seconds.
    pub fn hold(&mut self, duration: f64) -> &mut Self {
        let (_, v) = *self.keys.last().expect("a track has a key");
        self.to(duration, v)
    }

    /// Time of the last key.
    pub fn end(&self) -> f64 {
        self.keys.last().map_or(0.0, |k| k.0)
    }

    /// The value at time `t`.
    pub fn at(&self, t: f64) -> f64 {
        let i = self.keys.partition_point(|k| k.0 <= t);
        if i == 0 {
            return self.keys[0].1;
        }
        if i == self.keys.len() {
            return self.keys[i - 1].1;
        }
        let (t0, v0) = self.keys[i - 1];
        let (t1, v1) = self.keys[i];
        v0 + (v1 - v0) * min_jerk((t - t0) / (t1 - t0))
    }
}

/// A signal sampled every `step` seconds from time zero and read back as a uniform cubic
/// B-spline with the samples as control points: C², so its second derivative (what an
/// accelerometer sees) is continuous; it smooths the samples slightly (by at most
/// `step²·x″/6`). Outside the sampled span the end values hold.
#[derive(Debug, Clone)]
pub struct Sampled {
    step: f64,
    samples: Vec<f64>,
}

impl Sampled {
    /// Wrap samples taken every `step` seconds (at least one sample).
    pub fn new(step: f64, mut samples: Vec<f64>) -> Self {
        if samples.is_empty() {
            samples.push(0.0);
        }
        if samples.len() == 1 {
            samples.push(samples[0]);
        }
        Self { step, samples }
    }

    /// The value at time `t`.
    pub fn at(&self, t: f64) -> f64 {
        let last = self.samples.len() - 1;
        let x = (t / self.step).clamp(0.0, last as f64);
        let i = (x.floor() as usize).min(last - 1);
        let u = x - i as f64;
        let p = |k: isize| self.samples[(i as isize + k).clamp(0, last as isize) as usize];
        let (p0, p1, p2, p3) = (p(-1), p(0), p(1), p(2));
        let u2 = u * u;
        let u3 = u2 * u;
        let one = 1.0 - u;
        (one * one * one * p0
            + (3.0 * u3 - 6.0 * u2 + 4.0) * p1
            + (-3.0 * u3 + 3.0 * u2 + 3.0 * u + 1.0) * p2
            + u3 * p3)
            / 6.0
    }
}

/// A smooth zero-mean random process with standard deviation `sigma` and correlation time
/// `tau` seconds: an Ornstein–Uhlenbeck process sampled every τ/4 and read back as a C²
/// spline ([`Sampled`]), so its rates stay of order σ/τ — slow garment drift (the slowly
/// varying offset of Loose Inertial Poser, CVPR 2024) and postural sway are smooth, not
/// jittery, and do not shake the simulated gyroscope and accelerometer.
#[derive(Debug, Clone)]
pub struct RandomSignal(Sampled);

impl RandomSignal {
    /// Draw a new signal covering `duration` seconds.
    pub fn new<R: Rng + ?Sized>(rng: &mut R, sigma: f64, tau: f64, duration: f64) -> Self {
        let tau = tau.max(1e-6);
        let step = tau / 4.0;
        let n = (duration.max(0.0) / step).ceil() as usize + 4;
        let decay = (-step / tau).exp();
        let innovation = (1.0 - decay * decay).sqrt();
        // The spline averages neighbouring samples, (p₋₁ + 4p₀ + p₁)/6 at a knot; scale
        // the samples so the result keeps the standard deviation `sigma`.
        let spline_sd = ((18.0 + 16.0 * decay + 2.0 * decay * decay) / 36.0).sqrt();
        let scale = sigma / spline_sd;
        let mut samples = Vec::with_capacity(n);
        let mut x: f64 = StandardNormal.sample(rng);
        for _ in 0..n {
            samples.push(scale * x);
            let noise: f64 = StandardNormal.sample(rng);
            x = decay * x + innovation * noise;
        }
        Self(Sampled::new(step, samples))
    }

    /// A signal that is zero everywhere.
    pub fn zero() -> Self {
        Self(Sampled::new(1.0, vec![0.0]))
    }

    /// The value at time `t` (clamped to the sampled span).
    pub fn at(&self, t: f64) -> f64 {
        self.0.at(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn min_jerk_has_flat_ends() {
        assert_eq!(min_jerk(0.0), 0.0);
        assert!((min_jerk(1.0) - 1.0).abs() < 1e-15);
        assert!((min_jerk(0.5) - 0.5).abs() < 1e-15);
        let h = 1e-5;
        assert!((min_jerk(h) - min_jerk(0.0)) / h < 1e-6);
        assert!((min_jerk(1.0) - min_jerk(1.0 - h)) / h < 1e-6);
    }

    #[test]
    fn track_passes_through_keys_and_holds() {
        let mut track = Track::new(1.0);
        track.to(2.0, 3.0).hold(1.0).to(1.0, -1.0);
        assert_eq!(track.at(-1.0), 1.0);
        assert!((track.at(2.0) - 3.0).abs() < 1e-12);
        assert!((track.at(2.5) - 3.0).abs() < 1e-12);
        assert!((track.at(1.0) - 2.0).abs() < 1e-12);
        assert_eq!(track.at(10.0), -1.0);
        assert!((track.end() - 4.0).abs() < 1e-12);
    }

    #[test]
    fn random_signal_has_its_standard_deviation() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let signal = RandomSignal::new(&mut rng, 2.0, 0.5, 4000.0);
        let values: Vec<f64> = (0..80_000).map(|i| signal.at(i as f64 * 0.05)).collect();
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / values.len() as f64;
        assert!(mean.abs() < 0.1, "mean {mean}");
        assert!((var.sqrt() - 2.0).abs() < 0.15, "sd {}", var.sqrt());
        // Correlation at one tau is about 1/e.
        let lag = 10;
        let cov = values
            .windows(lag + 1)
            .map(|w| (w[0] - mean) * (w[lag] - mean))
            .sum::<f64>()
            / (values.len() - lag) as f64;
        let rho = cov / var;
        assert!((rho - (-1.0f64).exp()).abs() < 0.08, "rho {rho}");
        // Smooth: the rate stays of order sigma / tau.
        let rates: Vec<f64> = values.windows(2).map(|w| (w[1] - w[0]) / 0.05).collect();
        let rate_sd = (rates.iter().map(|r| r * r).sum::<f64>() / rates.len() as f64).sqrt();
        assert!(rate_sd < 3.0 * 2.0 / 0.5, "rate sd {rate_sd}");
    }
}
