//! `mocapd demo`: the whole system on one machine. The service runs on loopback, a
//! simulated garment streams into it over real UDP in real time, a compact table of live
//! joint angles refreshes a few times a second, everything is recorded to `demo.mcap`
//! (ground truth included), and at the end the accuracy against the simulator's truth is
//! printed, with the latency and memory the run needed.

use std::collections::HashMap;
use std::io::{IsTerminal, Write};
use std::net::UdpSocket;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use mocap_kinematics::{ErrorAccumulator, ErrorReport, Skeleton};
use mocap_sim::{Event, Looseness, MotionKind, Simulation, Subject, TrialSpec};
use nalgebra::UnitQuaternion;

use mocap_pipeline::JointFrame;
use mocap_service::{Config, LatencyStats, LoadedEstimator, Service, ServiceError};

use crate::simulate::trial::truth_records;
use crate::simulate::udp::live_epoch_ns;

/// What the demo streams.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Seconds of motion after the 3 s calibration hold.
    pub seconds: f64,
    /// The motion.
    pub motion: MotionKind,
    /// The garment.
    pub looseness: Looseness,
    /// Subject number (1–12).
    pub subject: u32,
    /// Seed of the trial.
    pub seed: u64,
    /// The recording.
    pub out: PathBuf,
    /// Draw the live table.
    pub table: bool,
    /// Address of the HTTP API and its live 3D view (default: loopback, a free port).
    pub http: Option<std::net::SocketAddr>,
}

/// What the demo measured.
#[derive(Debug, Clone)]
pub struct DemoSummary {
    /// Accuracy of the emitted frames against the simulator's truth.
    pub accuracy: ErrorReport,
    /// Frames emitted.
    pub frames: u64,
    /// Frame rate over the run, frames per second of hub time.
    pub frame_rate_hz: f64,
    /// Latency from a frame's time to its output.
    pub latency: LatencyStats,
    /// Per-frame processing, µs (p50, p99).
    pub processing_us: (f64, f64),
    /// Datagrams the garment sent, and the service received.
    pub datagrams: (u64, u64),
    /// Peak resident memory of the process, KiB (Linux `VmHWM`).
    pub peak_rss_kib: Option<u64>,
    /// The recording written.
    pub recording: PathBuf,
}

/// Run the demo with `config` (its sockets are moved to loopback with free ports).
pub async fn run(
    mut config: Config,
    estimator: LoadedEstimator,
    options: DemoOptions,
) -> Result<DemoSummary, ServiceError> {
    config.network.bind = "127.0.0.1:0".parse().expect("valid address");
    config.http.bind = options
        .http
        .unwrap_or_else(|| "127.0.0.1:0".parse().expect("valid address"));
    config.output.stdout = false;
    config.recording.path = Some(options.out.clone());
    let skeleton = config
        .load_skeleton()
        .map_err(|e| ServiceError::Output(e.to_string()))?;
    let service = Service::bind(config, skeleton.clone(), estimator)?;
    let target = service.garment_socket().local_addr;
    if let Some(addr) = service.http_addr() {
        println!("live 3D view: http://{addr}/ (HTTP API on the same address)");
    }
    let records = service.record_sender();
    let mut frames = service.subscribe();
    let subject = Subject::generate(options.subject, 0);
    let motion = options.motion.build(
        &subject,
        options.seconds,
        skeleton.segment_count(),
        options.seed,
    );
    let mut spec = TrialSpec::new("demo", subject, options.seed, options.looseness);
    spec.epoch_ns = live_epoch_ns() + 1_000_000_000;
    let sim = Simulation::new(spec, &skeleton, motion)
        .map_err(|e| ServiceError::Output(e.to_string()))?;
    let duration = sim.duration_s();
    let stop = Arc::new(AtomicBool::new(false));
    let streamer = {
        let stop = stop.clone();
        std::thread::spawn(move || {
            // The simulated garment stands in for hardware that has its own CPU.
            mocap_recording::run_in_background();
            stream(sim, target, &records, &stop)
        })
    };
    let done = Arc::new(tokio::sync::Notify::new());
    let run = {
        let done = done.clone();
        tokio::spawn(service.run(async move { done.notified().await }))
    };
    let mut table = Table::new(&skeleton, options.table);
    let mut collected: Vec<JointFrame> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs_f64(duration + 2.5);
    while Instant::now() < deadline {
        match tokio::time::timeout(Duration::from_millis(100), frames.recv()).await {
            Ok(Ok(frame)) => {
                table.show(&frame, duration);
                collected.push((*frame).clone());
            }
            Ok(Err(tokio::sync::broadcast::error::RecvError::Lagged(_))) | Err(_) => {}
            Ok(Err(tokio::sync::broadcast::error::RecvError::Closed)) => break,
        }
        if streamer.is_finished() && Instant::now() + Duration::from_millis(1200) > deadline {
            break;
        }
    }
    stop.store(true, Ordering::Relaxed);
    let (sent, truth) = streamer
        .join()
        .map_err(|_| ServiceError::Output("the garment streamer panicked".into()))??;
    done.notify_one();
    let summary = run
        .await
        .map_err(|e| ServiceError::Output(format!("the service task failed: {e}")))??;
    while let Ok(frame) = frames.try_recv() {
        collected.push((*frame).clone());
    }
    table.finish();
    let accuracy = accuracy(&skeleton, &collected, &truth);
    let span = match (collected.first(), collected.last()) {
        (Some(a), Some(b)) if b.time_ns > a.time_ns => (b.time_ns - a.time_ns) as f64 * 1e-9,
        _ => 0.0,
    };
    Ok(DemoSummary {
        accuracy,
        frames: summary.counters.frames,
        frame_rate_hz: if span > 0.0 {
            (collected.len() - 1) as f64 / span
        } else {
            0.0
        },
        latency: summary.latency,
        processing_us: summary.processing_us,
        datagrams: (sent, summary.counters.datagrams),
        peak_rss_kib: peak_rss_kib(),
        recording: options.out,
    })
}

type Truth = HashMap<u64, Vec<UnitQuaternion<f64>>>;

/// Send the trial's datagrams when the wall clock reaches their simulated receive times;
/// truth frames go to the recording and are kept for scoring.
fn stream(
    sim: Simulation,
    target: std::net::SocketAddr,
    records: &std::sync::mpsc::Sender<mocap_recording::Record>,
    stop: &AtomicBool,
) -> Result<(u64, Truth), ServiceError> {
    let socket = UdpSocket::bind("127.0.0.1:0").map_err(ServiceError::Socket)?;
    let skeleton = sim.skeleton().clone();
    let clock = mocap_service::HubClock::start();
    let mut truth = HashMap::new();
    let mut sent = 0;
    for event in sim {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let due = event.time_ns();
        let now = clock.now_ns();
        if due > now {
            std::thread::sleep(Duration::from_nanos(due - now));
        }
        match event {
            Event::Datagram(d) => {
                if socket.send_to(&d.bytes, target).is_ok() {
                    sent += 1;
                }
            }
            Event::Truth(frame) => {
                for record in truth_records(&frame, &skeleton) {
                    let _ = records.send(record);
                }
                truth.insert(frame.time_ns, frame.q_parent_child.clone());
            }
        }
    }
    Ok((sent, truth))
}

fn accuracy(skeleton: &Skeleton, frames: &[JointFrame], truth: &Truth) -> ErrorReport {
    let mut errors = ErrorAccumulator::for_skeleton(skeleton);
    for frame in frames.iter().filter(|f| f.calibrated) {
        let Some(true_joints) = truth.get(&frame.time_ns) else {
            continue;
        };
        let estimated: Vec<_> = frame
            .joints
            .iter()
            .map(|j| j.q.and_then(|q| mocap_kinematics::from_wxyz(q).ok()))
            .collect();
        let true_joints: Vec<_> = true_joints.iter().copied().map(Some).collect();
        errors
            .add_frame(&estimated, &true_joints)
            .expect("frames have the skeleton's joints");
    }
    errors.report()
}

/// Peak resident set size of this process, KiB (Linux only).
pub fn peak_rss_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The live table: joint Euler angles, redrawn in place about four times a second on a
/// terminal, or a one-line progress report every few seconds otherwise.
struct Table {
    names: Vec<String>,
    enabled: bool,
    terminal: bool,
    last: Option<Instant>,
    drawn: bool,
}

impl Table {
    fn new(skeleton: &Skeleton, enabled: bool) -> Self {
        Self {
            names: skeleton.joint_names(),
            enabled,
            terminal: std::io::stdout().is_terminal(),
            last: None,
            drawn: false,
        }
    }

    fn show(&mut self, frame: &JointFrame, duration: f64) {
        let interval = if self.terminal {
            Duration::from_millis(250)
        } else {
            Duration::from_secs(3)
        };
        if !self.enabled || self.last.is_some_and(|t| t.elapsed() < interval) {
            return;
        }
        self.last = Some(Instant::now());
        let mut out = String::new();
        let state = if frame.calibrated {
            "calibrated"
        } else {
            "waiting for the T-pose"
        };
        if !self.terminal {
            let valid = frame.joints.iter().filter(|j| j.valid).count();
            println!(
                "frame {} · {state} · {valid}/{} joints valid · trial {duration:.0} s",
                frame.frame,
                frame.joints.len()
            );
            return;
        }
        if self.drawn {
            out.push_str(&format!("\x1b[{}A", self.names.len() + 3));
        }
        out.push_str(&format!(
            "\x1b[2Kframe {:>8}  estimator {:<8}  {state}\n",
            frame.frame, frame.estimator
        ));
        out.push_str(&format!(
            "\x1b[2K{:<16} {:>8} {:>8} {:>8}   (Euler Z-Y'-X'', degrees)\n",
            "joint", "z", "y", "x"
        ));
        out.push_str("\x1b[2K\n");
        for (name, joint) in self.names.iter().zip(&frame.joints) {
            match joint.euler_zyx_deg {
                Some([z, y, x]) => {
                    out.push_str(&format!("\x1b[2K{name:<16} {z:>8.1} {y:>8.1} {x:>8.1}\n"))
                }
                None => out.push_str(&format!(
                    "\x1b[2K{name:<16} {:>8} {:>8} {:>8}\n",
                    "—", "—", "—"
                )),
            }
        }
        print!("{out}");
        let _ = std::io::stdout().flush();
        self.drawn = true;
    }

    fn finish(&mut self) {
        if self.enabled && self.drawn {
            println!();
        }
    }
}
