//! The `/status` document: what the service waits for, in words (`no datagram yet`,
//! `garment 2: calibrating — hold still`, …), every datagram counted, the recording, and per
//! garment its calibration, counters and each IMU's state.

use mocap_pipeline::{Hub, Pipeline};
use serde_json::{Value, json};

use crate::garments::{GarmentInfo, Roster};
use crate::metrics::IntakeCounters;
use crate::recorder::Recorder;

/// What the status is built from.
pub struct StatusInput<'a> {
    /// Hub time now, ns.
    pub now_ns: u64,
    /// Every datagram counted (pipelines' malformed ones merged in).
    pub intake: &'a IntakeCounters,
    /// The served garments.
    pub roster: &'a Roster,
    /// Their pipelines.
    pub hub: &'a Hub,
    /// The recording.
    pub recorder: &'a Recorder,
    /// A sensor silent this long is missing, ns.
    pub sensor_timeout_ns: u64,
}

/// The document.
pub fn document(input: &StatusInput<'_>) -> Value {
    let StatusInput {
        now_ns,
        intake,
        roster,
        hub,
        recorder,
        sensor_timeout_ns,
    } = *input;
    let mut waiting = Vec::new();
    if intake.received == 0 {
        waiting.push("no datagram yet".to_owned());
    } else if hub.garments().next().is_none() {
        waiting.push(format!(
            "no valid datagram of a served garment yet ({} received: {} malformed, {} from other garments, {} refused by authentication)",
            intake.received,
            intake.malformed.values().sum::<u64>(),
            intake.foreign_garment,
            intake.refused.values().flat_map(|r| r.values()).sum::<u64>(),
        ));
    }
    let mut garments = Vec::new();
    let mut frames = 0;
    let mut all_calibrated = roster.garments().next().is_some();
    for info in roster.garments() {
        let pipeline = hub.garment(info.id);
        let state = garment_state(
            info,
            pipeline,
            now_ns,
            sensor_timeout_ns,
            roster.is_listed(),
        );
        if let Some(state) = &state {
            waiting.push(format!("garment {}: {state}", info.id));
        }
        frames += pipeline.map_or(0, |p| p.counters().frames);
        all_calibrated &= pipeline.is_some_and(|p| p.calibration().is_some());
        garments.push(garment_document(info, pipeline, now_ns, state));
    }
    let state = waiting
        .first()
        .cloned()
        .unwrap_or_else(|| "running".to_owned());
    json!({
        "time_ns": now_ns,
        "state": state,
        "waiting_for": waiting,
        "frames": frames,
        "calibrated": all_calibrated,
        "datagrams": intake,
        "recording": {
            "path": recorder.path(),
            "dir": recorder.dir(),
            "dropped": recorder.dropped(),
            "failures": recorder.failures(),
            "last_failure": recorder.last_failure(),
        },
        "garments": garments,
    })
}

/// What a garment waits for, or `None` when it streams calibrated with every IMU present.
fn garment_state(
    info: &GarmentInfo,
    pipeline: Option<&Pipeline>,
    now_ns: u64,
    sensor_timeout_ns: u64,
    listed: bool,
) -> Option<String> {
    let Some(pipeline) = pipeline else {
        let how = if info.authenticated {
            "not heard yet (it must send authenticated datagrams)"
        } else {
            "not heard yet"
        };
        return listed.then(|| how.to_owned());
    };
    let skeleton = &info.skeleton;
    let missing: Vec<String> = skeleton
        .imu_slots()
        .zip(pipeline.sensor_status())
        .filter(|(_, (_, last))| {
            last.is_none_or(|t| i128::from(now_ns) - t > i128::from(sensor_timeout_ns))
        })
        .map(|(slot, _)| {
            format!(
                "{} {}",
                skeleton.segments()[slot.segment].name(),
                slot.index_in_segment
            )
        })
        .collect();
    if missing.len() == skeleton.imu_count() {
        return Some(if pipeline.is_idle() {
            "no sensor reading, frames paused (is the garment on and streaming?)".to_owned()
        } else {
            "no sensor reading (is the garment on and streaming?)".to_owned()
        });
    }
    let (searching, _) = pipeline.calibration_search();
    if pipeline.calibration().is_none() {
        return Some(if searching {
            "calibrating — hold still in the calibration pose".to_owned()
        } else {
            "not calibrated — POST /calibrate, then hold still".to_owned()
        });
    }
    if searching {
        return Some("recalibrating — hold still in the calibration pose".to_owned());
    }
    if !missing.is_empty() {
        return Some(format!("sensors missing: {}", missing.join(", ")));
    }
    None
}

fn garment_document(
    info: &GarmentInfo,
    pipeline: Option<&Pipeline>,
    now_ns: u64,
    state: Option<String>,
) -> Value {
    let Some(pipeline) = pipeline else {
        return json!({
            "id": info.id,
            "heard": false,
            "authenticated": info.authenticated,
            "skeleton": info.skeleton.name(),
            "state": state,
        });
    };
    let skeleton = &info.skeleton;
    let sensors: Vec<Value> = skeleton
        .imu_slots()
        .zip(pipeline.sensor_status())
        .map(|(slot, (status, last))| {
            let age_ms = last.map(|t| (i128::from(now_ns) - t) as f64 / 1e6);
            json!({
                "segment": skeleton.segments()[slot.segment].name(),
                "imu": slot.index_in_segment,
                "last_reading_age_ms": age_ms,
                "fusion": {
                    "initialised": status.initialised,
                    "resting": status.resting,
                    "mag_rejected": status.mag_rejected,
                    "accel_rejected": status.accel_rejected,
                    "gyro_bias_rad_per_s": status.gyro_bias_rad_per_s,
                },
            })
        })
        .collect();
    let (searching, last_error) = pipeline.calibration_search();
    json!({
        "id": info.id,
        "heard": true,
        "authenticated": info.authenticated,
        "skeleton": skeleton.name(),
        "state": state,
        "frames": pipeline.counters().frames,
        "frames_paused": pipeline.is_idle(),
        "estimator": pipeline.estimator_name(),
        "calibrated": pipeline.calibration().is_some(),
        "calibration": {
            "searching": searching,
            "last_rejection": last_error,
            "heading_deg": pipeline.calibration().map(|c| c.heading_rad.to_degrees()),
            "heading_reset_refused": pipeline.heading_reset_error(),
        },
        "counters": pipeline.counters(),
        "sensors": sensors,
    })
}
