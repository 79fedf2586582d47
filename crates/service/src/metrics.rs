//! Prometheus metrics of the live service (prometheus-client, OpenMetrics text format).
//!
//! What the hub saw of every datagram, counted from the first one whether or not any frame
//! was built: received, dropped between the socket and the frame loop (`ingest_dropped`),
//! malformed by reason, from a garment this hub does not serve, refused by authentication
//! by garment and reason (`unauthenticated`, `no_key`, `bad_tag`, `replayed`, `too_old`).
//! Then per garment (label `garment`): its datagram stream (lost, late, duplicated,
//! reordered), clock resets, samples, frames, calibrations and each IMU's status. Then the
//! frame latency and processing histograms, each output's sent/dropped/error counts, and the
//! recording: records dropped, failures, the recordings folder's size and its free space.
//!
//! The frame loop keeps plain cumulative counters (the pipeline is sans-IO);
//! [`Metrics`] copies their totals into the Prometheus counters, so the two never disagree.

use std::collections::BTreeMap;

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::Registry;

use mocap_pipeline::Counters;

use crate::sink::SinkStats;

/// Label of a malformed-datagram reason.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct ReasonLabel {
    /// `mocap_protocol::DecodeError::reason`.
    pub reason: String,
}

/// Label of one garment.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct GarmentLabel {
    /// The protocol garment id.
    pub garment: String,
}

/// Label of an authentication refusal: the garment it claimed and why.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RefusalLabel {
    /// The garment id the datagram carries.
    pub garment: String,
    /// `mocap_protocol::AuthError::reason`.
    pub reason: String,
}

/// Label of one IMU of one garment.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct SensorLabel {
    /// The protocol garment id.
    pub garment: String,
    /// Segment name.
    pub segment: String,
    /// IMU index on the segment.
    pub imu: String,
}

/// Label of one output.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct OutputLabel {
    /// The output's name (`stdout`, `jsonl`, `udp`, …).
    pub output: String,
}

/// What the hub counted before any garment's pipeline, cumulative.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct IntakeCounters {
    /// Datagrams read from the garment socket.
    pub received: u64,
    /// Datagrams dropped because the frame loop's queue was full.
    pub ingest_dropped: u64,
    /// Malformed datagrams by reason (`mocap_protocol::DecodeError::reason`), those the
    /// garments' pipelines refused included.
    pub malformed: BTreeMap<&'static str, u64>,
    /// Valid datagrams of a garment this hub does not serve.
    pub foreign_garment: u64,
    /// Datagrams refused by authentication, by garment id, then reason
    /// (`mocap_protocol::AuthError::reason`).
    pub refused: BTreeMap<u16, BTreeMap<&'static str, u64>>,
}

/// Per-garment counter families.
#[derive(Debug, Default)]
struct GarmentFamilies {
    datagrams: Family<GarmentLabel, Counter>,
    lost: Family<GarmentLabel, Counter>,
    late: Family<GarmentLabel, Counter>,
    duplicates: Family<GarmentLabel, Counter>,
    reordered: Family<GarmentLabel, Counter>,
    clock_resets: Family<GarmentLabel, Counter>,
    samples: Family<GarmentLabel, Counter>,
    frames: Family<GarmentLabel, Counter>,
    frames_uncalibrated: Family<GarmentLabel, Counter>,
    idle_pauses: Family<GarmentLabel, Counter>,
    frames_skipped_idle: Family<GarmentLabel, Counter>,
    calibrations: Family<GarmentLabel, Counter>,
    heading_resets: Family<GarmentLabel, Counter>,
    heading_resets_refused: Family<GarmentLabel, Counter>,
    calibrated: Family<GarmentLabel, Gauge>,
}

/// Every metric of the service, registered in one registry.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    received: Counter,
    ingest_dropped: Counter,
    malformed: Family<ReasonLabel, Counter>,
    foreign: Counter,
    refused: Family<RefusalLabel, Counter>,
    garment: GarmentFamilies,
    frame_latency: Histogram,
    frame_processing: Histogram,
    sensor_present: Family<SensorLabel, Gauge>,
    sensor_mag_rejected: Family<SensorLabel, Gauge>,
    output_sent: Family<OutputLabel, Counter>,
    output_dropped: Family<OutputLabel, Counter>,
    output_errors: Family<OutputLabel, Counter>,
    recording_dropped: Counter,
    recording_failures: Counter,
    recording_active: Gauge,
    recordings_dir_bytes: Gauge,
    recordings_free_bytes: Gauge,
    sensors: BTreeMap<u16, Vec<SensorLabel>>,
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}

/// Raise a cumulative counter to `total` (counters only grow).
fn set_total(counter: &Counter, total: u64) {
    counter.inc_by(total.saturating_sub(counter.get()));
}

fn garment_label(garment: u16) -> GarmentLabel {
    GarmentLabel {
        garment: garment.to_string(),
    }
}

fn gauge_value(value: u64) -> i64 {
    i64::try_from(value).unwrap_or(i64::MAX)
}

impl Metrics {
    /// Every metric at zero; garments are added with [`add_garment`](Self::add_garment).
    pub fn new() -> Self {
        let mut registry = Registry::with_prefix("mocapd");
        let metrics = Self {
            received: Counter::default(),
            ingest_dropped: Counter::default(),
            malformed: Family::default(),
            foreign: Counter::default(),
            refused: Family::default(),
            garment: GarmentFamilies::default(),
            // 1 ms to 1 s: the budget from a frame's time to its output is the jitter delay
            // (60 ms by default) plus processing.
            frame_latency: Histogram::new([
                0.001, 0.005, 0.01, 0.02, 0.04, 0.06, 0.061, 0.0625, 0.065, 0.07, 0.08, 0.1, 0.15,
                0.25, 0.5, 1.0,
            ]),
            // 10 µs to 33 ms (one frame period), fine enough for a p99 per scrape interval.
            frame_processing: Histogram::new([
                1e-5, 2e-5, 3e-5, 5e-5, 7.5e-5, 1e-4, 1.5e-4, 2e-4, 3e-4, 5e-4, 7.5e-4, 1e-3,
                1.5e-3, 2e-3, 5e-3, 1e-2, 3.3e-2,
            ]),
            sensor_present: Family::default(),
            sensor_mag_rejected: Family::default(),
            output_sent: Family::default(),
            output_dropped: Family::default(),
            output_errors: Family::default(),
            recording_dropped: Counter::default(),
            recording_failures: Counter::default(),
            recording_active: Gauge::default(),
            recordings_dir_bytes: Gauge::default(),
            recordings_free_bytes: Gauge::default(),
            sensors: BTreeMap::new(),
            registry: Registry::default(),
        };
        let m = &metrics;
        let counters: [(&str, &str, &Counter); 5] = [
            (
                "datagrams_received",
                "Datagrams read from the garment socket, valid or not",
                &m.received,
            ),
            (
                "ingest_dropped",
                "Datagrams dropped because the frame loop's queue was full",
                &m.ingest_dropped,
            ),
            (
                "datagrams_foreign_garment",
                "Valid datagrams from a garment this hub does not serve, ignored",
                &m.foreign,
            ),
            (
                "recording_dropped",
                "Records dropped because the disk fell behind",
                &m.recording_dropped,
            ),
            (
                "recording_failures",
                "Recordings stopped by a write error (disk full, I/O error)",
                &m.recording_failures,
            ),
        ];
        for (name, help, counter) in counters {
            registry.register(name, help, counter.clone());
        }
        registry.register(
            "datagrams_malformed",
            "Datagrams rejected by the decoder, by reason",
            m.malformed.clone(),
        );
        registry.register(
            "datagrams_refused",
            "Datagrams refused by authentication, by garment and reason",
            m.refused.clone(),
        );
        let g = &m.garment;
        let per_garment: [(&str, &str, &Family<GarmentLabel, Counter>); 14] = [
            (
                "garment_datagrams",
                "Datagrams admitted to the garment's pipeline",
                &g.datagrams,
            ),
            (
                "datagrams_lost",
                "Sequence numbers never received (given up on)",
                &g.lost,
            ),
            (
                "datagrams_late",
                "Datagrams that arrived after their sequence was given up",
                &g.late,
            ),
            (
                "datagrams_duplicate",
                "Duplicate datagrams dropped",
                &g.duplicates,
            ),
            (
                "datagrams_reordered",
                "Datagrams put back in sequence order",
                &g.reordered,
            ),
            (
                "clock_resets",
                "Device clock resets detected",
                &g.clock_resets,
            ),
            ("samples_fused", "IMU samples fused", &g.samples),
            ("frames", "Frames of joint angles emitted", &g.frames),
            (
                "frames_uncalibrated",
                "Frames emitted before calibration",
                &g.frames_uncalibrated,
            ),
            (
                "idle_pauses",
                "Times the garment fell silent and its frames paused",
                &g.idle_pauses,
            ),
            (
                "frames_skipped_idle",
                "Frames not built while the garment was silent",
                &g.frames_skipped_idle,
            ),
            ("calibrations", "Calibrations completed", &g.calibrations),
            ("heading_resets", "Heading resets done", &g.heading_resets),
            (
                "heading_resets_refused",
                "Heading resets refused (no calibration, an IMU missing, a segment tilted)",
                &g.heading_resets_refused,
            ),
        ];
        for (name, help, family) in per_garment {
            registry.register(name, help, family.clone());
        }
        registry.register(
            "garment_calibrated",
            "1 while the garment has a calibration",
            g.calibrated.clone(),
        );
        registry.register(
            "frame_latency_seconds",
            "Hub time from a frame's time to its output (jitter delay plus processing)",
            m.frame_latency.clone(),
        );
        registry.register(
            "frame_processing_seconds",
            "Wall time to build one frame",
            m.frame_processing.clone(),
        );
        registry.register(
            "sensor_present",
            "1 while an IMU delivers readings",
            m.sensor_present.clone(),
        );
        registry.register(
            "sensor_mag_rejected",
            "1 while an IMU's fusion rejects its magnetometer",
            m.sensor_mag_rejected.clone(),
        );
        registry.register(
            "output_frames_sent",
            "Frames an output sent",
            m.output_sent.clone(),
        );
        registry.register(
            "output_frames_dropped",
            "Frames an output dropped because its queue was full",
            m.output_dropped.clone(),
        );
        registry.register(
            "output_errors",
            "Frames an output failed to send",
            m.output_errors.clone(),
        );
        registry.register(
            "recording_active",
            "1 while a recording is being written",
            m.recording_active.clone(),
        );
        registry.register(
            "recordings_dir_bytes",
            "Disk space used by the recordings folder, bytes",
            m.recordings_dir_bytes.clone(),
        );
        registry.register(
            "recordings_free_bytes",
            "Space available to the service on the recordings folder's file system, bytes",
            m.recordings_free_bytes.clone(),
        );
        for reason in mocap_protocol::DecodeError::REASONS {
            let _ = m.malformed.get_or_create(&ReasonLabel {
                reason: reason.to_string(),
            });
        }
        Self {
            registry,
            ..metrics
        }
    }

    /// Show `garment` with every counter at zero and its IMUs, labelled `(segment, imu
    /// index)` in flat order, absent; `keyed` garments also show every refusal reason.
    pub fn add_garment(
        &mut self,
        garment: u16,
        sensors: impl IntoIterator<Item = (String, usize)>,
        keyed: bool,
    ) {
        let label = garment_label(garment);
        let g = &self.garment;
        for family in [
            &g.datagrams,
            &g.lost,
            &g.late,
            &g.duplicates,
            &g.reordered,
            &g.clock_resets,
            &g.samples,
            &g.frames,
            &g.frames_uncalibrated,
            &g.idle_pauses,
            &g.frames_skipped_idle,
            &g.calibrations,
            &g.heading_resets,
            &g.heading_resets_refused,
        ] {
            let _ = family.get_or_create(&label);
        }
        let _ = g.calibrated.get_or_create(&label);
        if keyed {
            for reason in mocap_protocol::AuthError::REASONS {
                let _ = self.refused.get_or_create(&RefusalLabel {
                    garment: label.garment.clone(),
                    reason: reason.to_string(),
                });
            }
        }
        let labels: Vec<SensorLabel> = sensors
            .into_iter()
            .map(|(segment, imu)| SensorLabel {
                garment: label.garment.clone(),
                segment,
                imu: imu.to_string(),
            })
            .collect();
        for sensor in &labels {
            let _ = self.sensor_present.get_or_create(sensor);
            let _ = self.sensor_mag_rejected.get_or_create(sensor);
        }
        self.sensors.insert(garment, labels);
    }

    /// Copy the socket reader's counts: datagrams received and dropped before the frame
    /// loop.
    pub fn observe_ingest(&self, received: u64, dropped: u64) {
        set_total(&self.received, received);
        set_total(&self.ingest_dropped, dropped);
    }

    /// Copy the hub's counts of every datagram.
    pub fn observe_intake(&self, intake: &IntakeCounters) {
        self.observe_ingest(intake.received, intake.ingest_dropped);
        for (reason, count) in &intake.malformed {
            let label = ReasonLabel {
                reason: reason.to_string(),
            };
            set_total(&self.malformed.get_or_create(&label), *count);
        }
        set_total(&self.foreign, intake.foreign_garment);
        for (garment, reasons) in &intake.refused {
            for (reason, count) in reasons {
                let label = RefusalLabel {
                    garment: garment.to_string(),
                    reason: reason.to_string(),
                };
                set_total(&self.refused.get_or_create(&label), *count);
            }
        }
    }

    /// Copy one garment's pipeline counters.
    pub fn observe_garment(&self, garment: u16, c: &Counters, calibrated: bool) {
        let label = garment_label(garment);
        let g = &self.garment;
        let sum = |f: fn(&mocap_pipeline::node::NodeCounters) -> u64| {
            c.nodes.values().map(f).sum::<u64>()
        };
        for (family, total) in [
            (&g.datagrams, c.datagrams),
            (&g.lost, sum(|n| n.lost)),
            (&g.late, sum(|n| n.late)),
            (&g.duplicates, sum(|n| n.duplicates)),
            (&g.reordered, sum(|n| n.reordered)),
            (&g.clock_resets, c.clock_resets),
            (&g.samples, c.samples),
            (&g.frames, c.frames),
            (&g.frames_uncalibrated, c.frames_uncalibrated),
            (&g.idle_pauses, c.idle_pauses),
            (&g.frames_skipped_idle, c.frames_skipped_idle),
            (&g.calibrations, c.calibrations),
            (&g.heading_resets, c.heading_resets),
            (&g.heading_resets_refused, c.heading_resets_refused),
        ] {
            set_total(&family.get_or_create(&label), total);
        }
        g.calibrated
            .get_or_create(&label)
            .set(i64::from(calibrated));
    }

    /// Record one frame of `garment`: its latency (s, hub time from frame time to output),
    /// its processing time (s), and which sensors were present and had their magnetometer
    /// rejected.
    pub fn frame(
        &self,
        garment: u16,
        latency_s: f64,
        processing_s: f64,
        present: &[bool],
        mag_rejected: &[bool],
    ) {
        self.frame_latency.observe(latency_s);
        self.frame_processing.observe(processing_s);
        let Some(labels) = self.sensors.get(&garment) else {
            return;
        };
        for ((label, present), rejected) in labels.iter().zip(present).zip(mag_rejected) {
            self.sensor_present
                .get_or_create(label)
                .set(i64::from(*present));
            self.sensor_mag_rejected
                .get_or_create(label)
                .set(i64::from(*rejected));
        }
    }

    /// Copy an output's counters.
    pub fn output(&self, name: &str, stats: SinkStats) {
        let label = OutputLabel {
            output: name.to_owned(),
        };
        set_total(&self.output_sent.get_or_create(&label), stats.sent);
        set_total(&self.output_dropped.get_or_create(&label), stats.dropped);
        set_total(&self.output_errors.get_or_create(&label), stats.errors);
    }

    /// The recording's state: records dropped and failures over the run (cumulative), and
    /// whether one is being written.
    pub fn recording(&self, dropped: u64, failures: u64, active: bool) {
        set_total(&self.recording_dropped, dropped);
        set_total(&self.recording_failures, failures);
        self.recording_active.set(i64::from(active));
    }

    /// The recordings folder's disk usage and the space free on its file system, bytes.
    pub fn recordings_space(&self, dir_bytes: u64, free_bytes: Option<u64>) {
        self.recordings_dir_bytes.set(gauge_value(dir_bytes));
        if let Some(free) = free_bytes {
            self.recordings_free_bytes.set(gauge_value(free));
        }
    }

    /// The OpenMetrics text exposition.
    pub fn render(&self) -> String {
        let mut text = String::new();
        prometheus_client::encoding::text::encode(&mut text, &self.registry)
            .expect("writing to a String cannot fail");
        text
    }
}

#[cfg(test)]
mod tests;
