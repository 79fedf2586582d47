//! Several garments on one hub. Each datagram names its garment in its header; [`Hub`]
//! checks the datagram once (size, magic, version, length, CRC — what needs no skeleton),
//! then hands it to that garment's own [`Pipeline`], built on the garment's first valid
//! datagram by a [`GarmentFactory`]. Every garment keeps its own skeleton, reorder windows,
//! clocks, fusion, calibration and estimator state, so one garment's faults never touch
//! another's frames. Like the pipeline it is sans-IO and judged only at the times it is
//! given, so replaying a hub's recorded datagrams reproduces every garment's frames; a
//! datagram given a time the hub has already been polled past is taken at that poll
//! ([`Hub::taken_at`], the time a live caller records).

use std::collections::BTreeMap;

use mocap_protocol::{SlotLimits, decode, decode_unverified};
use serde::Serialize;

use crate::pipeline::{Counters, FrameOutput, Pipeline};

/// Builds the pipeline of a garment the hub has not heard before.
pub trait GarmentFactory: Send {
    /// The pipeline for `garment_id`, or `None` when the hub does not serve that garment
    /// (not configured, or the hub is full); its datagrams are then counted and dropped.
    fn pipeline(&mut self, garment_id: u16) -> Option<Pipeline>;
}

impl<F: FnMut(u16) -> Option<Pipeline> + Send> GarmentFactory for F {
    fn pipeline(&mut self, garment_id: u16) -> Option<Pipeline> {
        self(garment_id)
    }
}

/// What the hub saw before any garment's pipeline: every datagram, counted at once.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct HubCounters {
    /// Datagrams received, valid or not.
    pub datagrams: u64,
    /// Datagrams refused before a garment could be told (`DecodeError::reason`).
    pub malformed: BTreeMap<&'static str, u64>,
    /// Valid datagrams of a garment the hub does not serve.
    pub refused_garment: u64,
}

impl HubCounters {
    /// Malformed datagrams of every reason.
    pub fn malformed_total(&self) -> u64 {
        self.malformed.values().sum()
    }
}

/// The pipelines of every garment heard, by garment id.
pub struct Hub {
    factory: Box<dyn GarmentFactory>,
    garments: BTreeMap<u16, Pipeline>,
    refused: Vec<u16>,
    counters: HubCounters,
    scratch: Vec<FrameOutput>,
    /// The latest hub time the hub was judged at (polled, or given a datagram), ns.
    judged_ns: u64,
}

impl Hub {
    /// A hub that builds each garment's pipeline with `factory`.
    pub fn new(factory: impl GarmentFactory + 'static) -> Self {
        Self {
            factory: Box::new(factory),
            garments: BTreeMap::new(),
            refused: Vec::new(),
            counters: HubCounters::default(),
            scratch: Vec::new(),
            judged_ns: 0,
        }
    }

    /// The hub time a datagram stamped `stamped_ns` is taken at: its stamp, or the latest
    /// time the hub was already judged at when that is later. A live caller stamps each
    /// datagram as the socket gives it, and may poll past the stamp (building the frames
    /// due in between without it) before the datagram reaches the hub; the datagram then
    /// counts from the poll on. A caller that records datagrams records this time, so a
    /// replay hands each one to the frame it reached live. Every push takes its datagram
    /// at this time.
    pub fn taken_at(&self, stamped_ns: u64) -> u64 {
        stamped_ns.max(self.judged_ns)
    }

    /// Take one datagram received at hub time `receive_ns`; frames that fell due before it
    /// arrived (of every garment) are appended to `out` first, as `(garment id, frame)`.
    pub fn push_datagram(
        &mut self,
        bytes: &[u8],
        receive_ns: u64,
        out: &mut Vec<(u16, FrameOutput)>,
    ) {
        self.push(bytes, receive_ns, out, false);
    }

    /// As [`push_datagram`](Self::push_datagram), for a datagram whose authentication the
    /// caller has already checked ([`Pipeline::push_verified`]): the live service after its
    /// `mocap_protocol::Verifier`, and replay, whose recorded datagrams were admitted live.
    pub fn push_verified(
        &mut self,
        bytes: &[u8],
        receive_ns: u64,
        out: &mut Vec<(u16, FrameOutput)>,
    ) {
        self.push(bytes, receive_ns, out, true);
    }

    fn push(
        &mut self,
        bytes: &[u8],
        receive_ns: u64,
        out: &mut Vec<(u16, FrameOutput)>,
        verified: bool,
    ) {
        let receive_ns = self.taken_at(receive_ns);
        self.poll(receive_ns, out);
        self.counters.datagrams += 1;
        let decoded = if verified {
            decode_unverified(bytes, &SlotLimits::UNRESTRICTED)
        } else {
            decode(bytes, &SlotLimits::UNRESTRICTED)
        };
        let garment_id = match decoded {
            Ok(view) => view.header().garment_id,
            Err(error) => {
                *self.counters.malformed.entry(error.reason()).or_insert(0) += 1;
                return;
            }
        };
        if !self.garments.contains_key(&garment_id) {
            if self.refused.contains(&garment_id) {
                self.counters.refused_garment += 1;
                return;
            }
            match self.factory.pipeline(garment_id) {
                Some(pipeline) => {
                    self.garments.insert(garment_id, pipeline);
                }
                None => {
                    self.refused.push(garment_id);
                    self.counters.refused_garment += 1;
                    return;
                }
            }
        }
        let pipeline = self.garments.get_mut(&garment_id).expect("inserted above");
        if verified {
            pipeline.push_verified(bytes, receive_ns, &mut self.scratch);
        } else {
            pipeline.push_datagram(bytes, receive_ns, &mut self.scratch);
        }
        out.extend(self.scratch.drain(..).map(|frame| (garment_id, frame)));
    }

    /// Emit every frame of every garment due at or before hub time `now_ns`.
    pub fn poll(&mut self, now_ns: u64, out: &mut Vec<(u16, FrameOutput)>) {
        self.judged_ns = self.judged_ns.max(now_ns);
        for (&garment_id, pipeline) in &mut self.garments {
            pipeline.poll(now_ns, &mut self.scratch);
            out.extend(self.scratch.drain(..).map(|frame| (garment_id, frame)));
        }
    }

    /// Frames each garment's pipeline has built so far (held ones included), by garment.
    pub fn frames_built(&self) -> impl Iterator<Item = (u16, u64)> + '_ {
        self.garments
            .iter()
            .map(|(&id, pipeline)| (id, pipeline.counters().frames))
    }

    /// Hands out every frame a garment's pipeline still holds for a batch
    /// ([`Pipeline::batch_estimates`], [`Pipeline::flush`]).
    pub fn flush(&mut self, out: &mut Vec<(u16, FrameOutput)>) {
        for (&garment_id, pipeline) in &mut self.garments {
            pipeline.flush(&mut self.scratch);
            out.extend(self.scratch.drain(..).map(|frame| (garment_id, frame)));
        }
    }

    /// What the hub itself counted.
    pub fn counters(&self) -> &HubCounters {
        &self.counters
    }

    /// The garments heard and served, by id.
    pub fn garments(&self) -> impl Iterator<Item = (u16, &Pipeline)> {
        self.garments.iter().map(|(&id, p)| (id, p))
    }

    /// The pipeline of `garment_id`, if it has been heard.
    pub fn garment(&self, garment_id: u16) -> Option<&Pipeline> {
        self.garments.get(&garment_id)
    }

    /// The pipeline of `garment_id`, mutably (to request a calibration).
    pub fn garment_mut(&mut self, garment_id: u16) -> Option<&mut Pipeline> {
        self.garments.get_mut(&garment_id)
    }

    /// Every pipeline, mutably.
    pub fn garments_mut(&mut self) -> impl Iterator<Item = (u16, &mut Pipeline)> {
        self.garments.iter_mut().map(|(&id, p)| (id, p))
    }

    /// The counters of every garment summed with the hub's: what a single-garment pipeline
    /// would have counted (per-IMU `missing_frames` stay per garment and are left empty;
    /// node keys are `garment/node`, so they never collide).
    pub fn total_counters(&self) -> Counters {
        let mut total = Counters {
            datagrams: self.counters.datagrams,
            malformed: self.counters.malformed.clone(),
            foreign_garment: self.counters.refused_garment,
            ..Counters::default()
        };
        for pipeline in self.garments.values() {
            let c = pipeline.counters();
            for (reason, n) in &c.malformed {
                *total.malformed.entry(reason).or_insert(0) += n;
            }
            total.foreign_garment += c.foreign_garment;
            total.samples += c.samples;
            total.samples_out_of_order += c.samples_out_of_order;
            total.samples_rejected += c.samples_rejected;
            total.clock_resets += c.clock_resets;
            total.frames += c.frames;
            total.frames_uncalibrated += c.frames_uncalibrated;
            total.idle_pauses += c.idle_pauses;
            total.frames_skipped_idle += c.frames_skipped_idle;
            total.calibrations += c.calibrations;
            total.calibration_windows_rejected += c.calibration_windows_rejected;
            total.heading_resets += c.heading_resets;
            total.heading_resets_refused += c.heading_resets_refused;
            for (node, n) in &c.nodes {
                total.nodes.insert(node.clone(), *n);
            }
        }
        total
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Baseline, PipelineSettings};
    use mocap_kinematics::Skeleton;
    use mocap_protocol::{Authenticator, BatchHeader, Sample, Slot, encode_authenticated_to_vec};

    fn hub() -> Hub {
        Hub::new(|garment_id: u16| {
            let skeleton = Skeleton::default_13();
            let settings = PipelineSettings {
                garment_id: Some(garment_id),
                ..PipelineSettings::default()
            };
            Pipeline::new(
                settings,
                skeleton.clone(),
                Box::new(Baseline::new(skeleton)),
            )
            .ok()
        })
    }

    fn authenticated() -> Vec<u8> {
        let header = BatchHeader {
            garment_id: 3,
            node_id: 1,
            sequence: 9,
            timestamp_us: 1_000_000,
            sample_period_us: 10_000,
        };
        let sample = Sample {
            slot: Slot { segment: 0, imu: 0 },
            tick: 0,
            accelerometer: [0.0, 0.0, 9.81],
            gyroscope: [0.0; 3],
            magnetometer: [20.0, 0.0, -40.0],
            temperature: 30.0,
            ir_proximity: None,
        };
        encode_authenticated_to_vec(&header, &[sample], &Authenticator::new(&[7; 32]).unwrap())
            .unwrap()
    }

    #[test]
    fn an_authenticated_datagram_is_admitted_only_as_verified() {
        let bytes = authenticated();
        let mut out = Vec::new();
        let mut plain = hub();
        plain.push_datagram(&bytes, 1_000_000_000, &mut out);
        assert_eq!(plain.counters().malformed.get("version"), Some(&1));
        assert!(
            plain.garment(3).is_none(),
            "a version-2 datagram is not decoded"
        );

        let mut verified = hub();
        verified.push_verified(&bytes, 1_000_000_000, &mut out);
        assert_eq!(verified.counters().malformed_total(), 0);
        let pipeline = verified.garment(3).expect("the garment was heard");
        assert_eq!(pipeline.counters().malformed_total(), 0);
        assert_eq!(pipeline.counters().datagrams, 1, "its pipeline took it");
    }
}
