//! Garment nodes on the network: their sample clocks (offset, drift, jumps), how they batch
//! samples into datagrams, and what the WiFi does to those datagrams on the way to the hub
//! (latency, jitter, loss, duplication, reordering).

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp};
use serde::{Deserialize, Serialize};

/// What the network does to datagrams.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NetworkSpec {
    /// Smallest one-way latency, ms.
    pub latency_ms: f64,
    /// Mean of the exponentially distributed extra latency (jitter), ms.
    pub jitter_ms: f64,
    /// Largest extra latency, ms (a WiFi retry gives up after that).
    pub max_jitter_ms: f64,
    /// Probability that a datagram is lost.
    pub loss: f64,
    /// Probability that a datagram arrives twice.
    pub duplicate: f64,
    /// Probability that a datagram is held back 5–30 ms, arriving after later ones.
    pub reorder: f64,
}

impl Default for NetworkSpec {
    /// A good home WiFi: 2 ms plus 1.5 ms mean jitter, nothing lost.
    fn default() -> Self {
        Self {
            latency_ms: 2.0,
            jitter_ms: 1.5,
            max_jitter_ms: 40.0,
            loss: 0.0,
            duplicate: 0.0,
            reorder: 0.0,
        }
    }
}

impl NetworkSpec {
    /// Largest delay a datagram can have, s (bounds how long the simulator holds events).
    pub fn max_delay_s(&self) -> f64 {
        (self.latency_ms + self.max_jitter_ms + if self.reorder > 0.0 { 30.0 } else { 0.0 }) * 1e-3
    }

    /// The receive delays of one datagram, s: empty if lost, two if duplicated.
    pub fn delays(&self, rng: &mut ChaCha8Rng) -> Vec<f64> {
        if rng.random_bool(self.loss.clamp(0.0, 1.0)) {
            return Vec::new();
        }
        let copies = if rng.random_bool(self.duplicate.clamp(0.0, 1.0)) {
            2
        } else {
            1
        };
        (0..copies)
            .map(|_| {
                let jitter = if self.jitter_ms > 0.0 {
                    Exp::new(1.0 / self.jitter_ms)
                        .expect("positive rate")
                        .sample(rng)
                        .min(self.max_jitter_ms)
                } else {
                    0.0
                };
                let held = if rng.random_bool(self.reorder.clamp(0.0, 1.0)) {
                    rng.random_range(5.0..30.0)
                } else {
                    0.0
                };
                (self.latency_ms + jitter + held) * 1e-3
            })
            .collect()
    }
}

/// A deliberate fault, for testing the service's robustness.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Fault {
    /// The node sends nothing from `start_s` to `end_s` (trial time).
    Silence {
        /// Node id.
        node: u8,
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
    },
    /// The node's device clock jumps by `jump_us` at `at_s` (a reset or resync).
    ClockJump {
        /// Node id.
        node: u8,
        /// When, s.
        at_s: f64,
        /// Jump, µs (may be negative).
        jump_us: i64,
    },
}

/// True time of the earliest possible first sample of a node, s.
pub const FIRST_SAMPLE_S: f64 = 0.05;

/// A node's sample clock: ticks at a fixed device period, with a boot offset and a drift
/// against true (hub) time.
#[derive(Debug, Clone)]
pub struct NodeClock {
    /// Device time of tick 0, µs.
    pub boot_us: u64,
    /// Sample period in device time, µs.
    pub period_us: u32,
    /// Device clock rate error, parts per million (positive runs fast).
    pub drift_ppm: f64,
    /// True time of tick 0, s.
    pub phase_s: f64,
    /// Accumulated device-clock jumps, µs.
    pub jump_us: i64,
}

impl NodeClock {
    /// A node clock with a random boot time, drift (±40 ppm, typical crystals) and phase.
    pub fn random(rng: &mut ChaCha8Rng, sample_rate_hz: f64) -> Self {
        let period_us = (1e6 / sample_rate_hz).round().max(1.0) as u32;
        Self {
            boot_us: rng.random_range(5_000_000..3_600_000_000),
            period_us,
            drift_ppm: rng.random_range(-40.0..40.0),
            // Sampling starts a little after the motion does, so the first readings'
            // finite differences never reach before the motion's start.
            phase_s: FIRST_SAMPLE_S + rng.random_range(0.0..f64::from(period_us) * 1e-6),
            jump_us: 0,
        }
    }

    /// True time of tick `k`, s.
    pub fn tick_time_s(&self, k: u64) -> f64 {
        self.phase_s + (k as f64) * f64::from(self.period_us) * 1e-6 / (1.0 + self.drift_ppm * 1e-6)
    }

    /// Device timestamp of tick `k`, µs.
    pub fn tick_device_us(&self, k: u64) -> u64 {
        let t = self.boot_us as i128
            + i128::from(self.jump_us)
            + i128::from(self.period_us) * k as i128;
        t.clamp(0, i128::from(u64::MAX)) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn drifting_clock_ticks_at_its_rate() {
        let clock = NodeClock {
            boot_us: 1_000,
            period_us: 10_000,
            drift_ppm: 100.0,
            phase_s: 0.0,
            jump_us: 0,
        };
        // 100 ppm fast: 100 000 device ticks of 10 ms take 999.9 s of true time.
        assert!((clock.tick_time_s(100_000) - 1000.0 / 1.0001).abs() < 1e-9);
        assert_eq!(clock.tick_device_us(3), 31_000);
    }

    #[test]
    fn network_loses_and_duplicates_at_its_rates() {
        let spec = NetworkSpec {
            loss: 0.1,
            duplicate: 0.05,
            ..NetworkSpec::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n = 20_000;
        let counts: Vec<usize> = (0..n).map(|_| spec.delays(&mut rng).len()).collect();
        let lost = counts.iter().filter(|c| **c == 0).count() as f64 / n as f64;
        let doubled = counts.iter().filter(|c| **c == 2).count() as f64 / n as f64;
        assert!((lost - 0.1).abs() < 0.01, "{lost}");
        assert!((doubled - 0.045).abs() < 0.01, "{doubled}");
        let delays: Vec<f64> = (0..1000)
            .flat_map(|_| NetworkSpec::default().delays(&mut rng))
            .collect();
        assert!(
            delays
                .iter()
                .all(|d| *d >= 0.002 && *d <= NetworkSpec::default().max_delay_s())
        );
    }
}
