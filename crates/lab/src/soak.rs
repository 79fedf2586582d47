//! `mocapd soak`: the live service under sustained load, measured from outside it.
//!
//! The real `mocapd run` runs as a child process serving N garments, optionally pinned to
//! one CPU. N simulated garments stream into it over loopback UDP in real time from this
//! process (on the other CPUs): one simulator thread per garment runs ahead into a bounded
//! queue, and one sender thread sends every datagram when its simulated receive time comes.
//! Every few seconds the soak scrapes the service's `/metrics`, reads its resident memory
//! (`/proc/<pid>/status`) and its socket's kernel drop counter (`/proc/net/udp`), so the
//! figures are those an operator would see: frames emitted against the 30 fps that N
//! garments ask for, datagrams dropped by the kernel and by the service, processing and
//! latency p99 per interval, memory over time.
//!
//! [`capacity`] repeats the soak with more and more garments until the service no longer
//! keeps up: the most garments one core sustains at 30 fps.

use std::collections::{BTreeMap, BinaryHeap};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::time::{Duration, Instant};

use mocap_kinematics::Skeleton;
use mocap_sim::{Event, Looseness, MotionKind, Simulation, Subject, TrialSpec};
use serde::Serialize;

use crate::LabError;

/// The frame rate every garment's frames are due at (the paper's 30 samples/s).
const FRAME_RATE_HZ: f64 = 30.0;
/// Seconds from the first datagram before the figures count: the service's sockets and
/// pipelines warm up, the garments calibrate (the simulated 3 s T-pose).
const WARM_UP_S: f64 = 5.0;
/// Datagrams each garment's simulator may run ahead of the sender.
const AHEAD_DATAGRAMS: usize = 1 << 16;

/// What a soak runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SoakOptions {
    /// The `mocapd` executable whose `run` is measured.
    #[serde(skip)]
    pub service_exe: PathBuf,
    /// Garments streaming at once (ids 1..=N, each listed in the service's config).
    pub garments: u16,
    /// Seconds of motion each garment streams (after the simulated 3 s calibration pose).
    pub seconds: f64,
    /// Skeleton (and so IMUs per garment): default_13, default_13_2imu, default_15.
    pub skeleton: String,
    /// IMU sample rate, Hz.
    pub sample_rate_hz: f64,
    /// Garment preset of the simulated garments.
    #[serde(serialize_with = "looseness_name")]
    pub looseness: Looseness,
    /// More arguments for `mocapd run` (e.g. `--estimator e2e`).
    pub service_args: Vec<String>,
    /// Pin the service to this CPU (the senders then use the others).
    pub service_cpu: Option<usize>,
    /// Seconds between two samples of the service's metrics.
    pub sample_every_s: f64,
    /// Seed of the simulated garments.
    pub seed: u64,
}

fn looseness_name<S: serde::Serializer>(looseness: &Looseness, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(looseness.name())
}

/// One sample of the service, `t_s` after the streams started.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SoakSample {
    /// Seconds since the first datagram was due.
    pub t_s: f64,
    /// The service's resident set, KiB.
    pub rss_kib: u64,
    /// Frames emitted so far, all garments.
    pub frames: u64,
    /// Datagrams the service received so far.
    pub datagrams_received: u64,
    /// Datagrams the service dropped so far because its frame loop's queue was full.
    pub service_dropped: u64,
    /// Datagrams the kernel dropped so far at the service's socket (receive buffer full).
    pub kernel_dropped: u64,
    /// p99 of the frame processing time since the previous sample, µs (interpolated in the
    /// service's histogram buckets).
    pub processing_p99_us: Option<f64>,
    /// p99 of the latency from a frame's time to its output since the previous sample, ms.
    pub latency_p99_ms: Option<f64>,
}

/// What a soak measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SoakReport {
    /// What ran.
    pub options: SoakOptions,
    /// IMUs per garment.
    pub imus_per_garment: usize,
    /// Every sample.
    pub samples: Vec<SoakSample>,
    /// Datagrams the senders sent (and the OS accepted).
    pub datagrams_sent: u64,
    /// Datagrams the OS refused to send.
    pub send_errors: u64,
    /// How late the sender was at worst, ms (a soak whose sender fell behind measures the
    /// sender, not the service).
    pub sender_late_max_ms: f64,
    /// The steady window (after warm-up, while every garment streamed), s.
    pub steady_s: f64,
    /// Frames emitted in the steady window.
    pub steady_frames: u64,
    /// Frames due in the steady window: 30 fps for each garment.
    pub steady_frames_expected: f64,
    /// Processing p99 over the steady window, µs.
    pub processing_p99_us: Option<f64>,
    /// Latency p99 over the steady window, ms.
    pub latency_p99_ms: Option<f64>,
    /// Resident set growth over the steady window, KiB per minute (least-squares slope).
    pub rss_growth_kib_per_min: Option<f64>,
    /// How `mocapd run` ended (its exit code; `None`: killed by a signal).
    pub service_exit: Option<i32>,
}

impl SoakReport {
    /// Frames emitted over frames due in the steady window.
    pub fn frame_ratio(&self) -> f64 {
        if self.steady_frames_expected > 0.0 {
            self.steady_frames as f64 / self.steady_frames_expected
        } else {
            0.0
        }
    }

    /// Datagrams lost on the hub (kernel and service) per datagram sent.
    pub fn loss_ratio(&self) -> f64 {
        let last = self.samples.last();
        let lost = last.map_or(0, |s| s.kernel_dropped + s.service_dropped);
        lost as f64 / self.datagrams_sent.max(1) as f64
    }

    /// Whether the sender kept to its schedule (within 50 ms), so the figures are the
    /// service's.
    pub fn sender_kept_up(&self) -> bool {
        self.sender_late_max_ms <= 50.0
    }

    /// Whether the service kept up: ≥ 99 % of the frames due, ≤ 0.1 % of the datagrams lost,
    /// latency p99 within the 60 ms jitter delay plus one frame period, a clean exit.
    pub fn sustained(&self) -> bool {
        self.frame_ratio() >= 0.99
            && self.loss_ratio() <= 0.001
            && self
                .latency_p99_ms
                .is_some_and(|p| p <= 60.0 + 1e3 / FRAME_RATE_HZ)
            && self.service_exit == Some(0)
    }

    /// Write the report as JSON.
    pub fn write_json(&self, path: &Path) -> Result<(), LabError> {
        write_json(self, path)
    }

    /// The report as Markdown: settings, every sample, the totals.
    pub fn to_markdown(&self) -> String {
        let o = &self.options;
        let mut out = format!(
            "soak: {} garments × {} IMUs × {} Hz, {} s of motion each, `mocapd run{}`{}\n\n",
            o.garments,
            self.imus_per_garment,
            o.sample_rate_hz,
            o.seconds,
            o.service_args
                .iter()
                .map(|a| format!(" {a}"))
                .collect::<String>(),
            o.service_cpu
                .map(|c| format!(" pinned to CPU {c}"))
                .unwrap_or_default(),
        );
        out.push_str(
            "| t (s) | RSS (MiB) | frames | datagrams received | dropped (service) | dropped (kernel) | processing p99 (µs) | latency p99 (ms) |\n",
        );
        out.push_str("|---:|---:|---:|---:|---:|---:|---:|---:|\n");
        let opt = |v: Option<f64>, digits: usize| {
            v.map_or_else(|| "–".to_string(), |v| format!("{v:.digits$}"))
        };
        for s in &self.samples {
            out.push_str(&format!(
                "| {:.0} | {:.1} | {} | {} | {} | {} | {} | {} |\n",
                s.t_s,
                s.rss_kib as f64 / 1024.0,
                s.frames,
                s.datagrams_received,
                s.service_dropped,
                s.kernel_dropped,
                opt(s.processing_p99_us, 0),
                opt(s.latency_p99_ms, 1),
            ));
        }
        let rss: Vec<u64> = self.samples.iter().map(|s| s.rss_kib).collect();
        out.push_str(&format!(
            "\nsteady {:.0} s: frames {} of {:.0} due ({:.2} %); datagrams sent {}, lost {:.3} % (kernel {}, service {}); processing p99 {} µs, latency p99 {} ms; RSS {:.1}–{:.1} MiB, growth {} KiB/min; sender late ≤ {:.1} ms; service exit {}; {}\n",
            self.steady_s,
            self.steady_frames,
            self.steady_frames_expected,
            100.0 * self.frame_ratio(),
            self.datagrams_sent,
            100.0 * self.loss_ratio(),
            self.samples.last().map_or(0, |s| s.kernel_dropped),
            self.samples.last().map_or(0, |s| s.service_dropped),
            opt(self.processing_p99_us, 0),
            opt(self.latency_p99_ms, 1),
            rss.iter().min().copied().unwrap_or(0) as f64 / 1024.0,
            rss.iter().max().copied().unwrap_or(0) as f64 / 1024.0,
            opt(self.rss_growth_kib_per_min, 1),
            self.sender_late_max_ms,
            self.service_exit
                .map_or_else(|| "by a signal".to_string(), |c| c.to_string()),
            if !self.sender_kept_up() {
                "INCONCLUSIVE: the sender fell behind"
            } else if self.sustained() {
                "sustained"
            } else {
                "NOT sustained"
            },
        ));
        out
    }
}

/// Write `value` to `path` as pretty JSON.
fn write_json(value: &impl Serialize, path: &Path) -> Result<(), LabError> {
    let text = serde_json::to_string_pretty(value).expect("serialisable");
    crate::write_atomically(path, (text + "\n").as_bytes())
        .map_err(|source| io_error(path, "write", source))
}

/// Run one soak. `stop` ends it early (the figures so far are reported).
pub fn soak(options: &SoakOptions, stop: &AtomicBool) -> Result<SoakReport, LabError> {
    let skeleton = mocap_service::config::skeleton_by_name(&options.skeleton)
        .map_err(|e| LabError::Setting(e.to_string()))?;
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if options.garments == 0
        || !positive(options.seconds)
        || !positive(options.sample_every_s)
        || !positive(options.sample_rate_hz)
    {
        return Err(LabError::Setting(
            "soak needs at least one garment and positive --seconds, --sample-every and --rate-hz"
                .into(),
        ));
    }
    let scratch = std::env::temp_dir().join(format!("mocapd-soak-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).map_err(|e| io_error(&scratch, "create", e))?;
    let udp_port = free_port(|| UdpSocket::bind("127.0.0.1:0").and_then(|s| s.local_addr()))?;
    let http_port = free_port(|| TcpListener::bind("127.0.0.1:0").and_then(|s| s.local_addr()))?;
    let garment_addr = SocketAddr::from(([127, 0, 0, 1], udp_port));
    let http_addr = SocketAddr::from(([127, 0, 0, 1], http_port));
    let config = scratch.join("mocapd.toml");
    let text = service_config(
        options,
        garment_addr,
        http_addr,
        &scratch.join("recordings"),
    );
    std::fs::write(&config, text).map_err(|e| io_error(&config, "write", e))?;
    let log = scratch.join("service.log");
    let mut service = Service::spawn(options, &config, &log)?;
    let result = drive(
        options,
        &skeleton,
        &mut service,
        garment_addr,
        http_addr,
        stop,
    );
    let exit = service.stop();
    let _ = std::fs::remove_dir_all(&scratch);
    let mut report = result?;
    report.service_exit = exit;
    Ok(report)
}

/// Start the streams, sample the service until they end, and sum up.
fn drive(
    options: &SoakOptions,
    skeleton: &Skeleton,
    service: &mut Service,
    garment_addr: SocketAddr,
    http_addr: SocketAddr,
    stop: &AtomicBool,
) -> Result<SoakReport, LabError> {
    service.wait_ready(http_addr)?;
    let ready = Arc::new(AtomicUsize::new(0));
    let (queues, producers): (Vec<_>, Vec<_>) = (1..=options.garments)
        .map(|id| {
            let (send, receive) = sync_channel(AHEAD_DATAGRAMS);
            let producer = start_garment(options, skeleton, id, send, Arc::clone(&ready));
            (receive, producer)
        })
        .unzip();
    // The clock starts when every simulator has filled its queue (or finished): a short
    // run is then wholly simulated before it is sent, and a long one keeps that lead.
    while ready.load(Ordering::Relaxed) < usize::from(options.garments)
        && !stop.load(Ordering::Relaxed)
    {
        std::thread::sleep(Duration::from_millis(20));
    }
    let done = AtomicBool::new(false);
    // Set when the service cannot be scraped any more: the sender stops too.
    let abort = AtomicBool::new(false);
    let (sent, samples) = std::thread::scope(|scope| {
        let sender = scope.spawn(|| {
            let _ = pin_away_from(options.service_cpu);
            let should_stop = || stop.load(Ordering::Relaxed) || abort.load(Ordering::Relaxed);
            let result = send_paced(queues, garment_addr, should_stop);
            done.store(true, Ordering::Relaxed);
            result
        });
        let started = Instant::now();
        let mut samples = Vec::new();
        let mut previous: Option<Scrape> = None;
        let mut next = started + Duration::from_secs_f64(options.sample_every_s);
        loop {
            let finished = done.load(Ordering::Relaxed);
            if !finished {
                std::thread::sleep(
                    next.saturating_duration_since(Instant::now())
                        .min(Duration::from_millis(200)),
                );
                if Instant::now() < next {
                    continue;
                }
                next += Duration::from_secs_f64(options.sample_every_s);
            } else {
                // The last frames leave after the jitter delay.
                std::thread::sleep(Duration::from_millis(300));
            }
            let scrape = match Scrape::take(http_addr, service.pid(), garment_addr.port()) {
                Ok(scrape) => scrape,
                Err(error) => {
                    abort.store(true, Ordering::Relaxed);
                    let _ = sender.join();
                    return Err(error);
                }
            };
            samples.push(scrape.sample(started.elapsed().as_secs_f64(), previous.as_ref()));
            previous = Some(scrape);
            if finished {
                break;
            }
        }
        let sent = sender
            .join()
            .map_err(|_| LabError::Soak("the soak's sender panicked".into()))??;
        Ok::<_, LabError>((sent, samples))
    })?;
    for producer in producers {
        producer
            .join()
            .map_err(|_| LabError::Soak("a soak simulator panicked".into()))??;
    }
    Ok(summarise(options, skeleton, samples, sent))
}

/// The totals and the steady window of a run.
fn summarise(
    options: &SoakOptions,
    skeleton: &Skeleton,
    samples: Vec<(SoakSample, Histograms)>,
    sent: Sent,
) -> SoakReport {
    // Steady: after the warm-up, up to the last sample taken while every garment streamed.
    let stream_end_s = sent.last_due_s;
    let steady: Vec<&(SoakSample, Histograms)> = samples
        .iter()
        .filter(|(s, _)| s.t_s >= WARM_UP_S && s.t_s <= stream_end_s)
        .collect();
    let (first, last) = (steady.first(), steady.last());
    let (steady_s, steady_frames, processing, latency) = match (first, last) {
        (Some(a), Some(b)) if b.0.t_s > a.0.t_s => (
            b.0.t_s - a.0.t_s,
            b.0.frames - a.0.frames,
            b.1.processing.since(&a.1.processing).quantile(0.99),
            b.1.latency.since(&a.1.latency).quantile(0.99),
        ),
        _ => (0.0, 0, None, None),
    };
    let rss_growth = slope(
        &steady
            .iter()
            .map(|(s, _)| (s.t_s / 60.0, s.rss_kib as f64))
            .collect::<Vec<_>>(),
    );
    SoakReport {
        options: options.clone(),
        imus_per_garment: skeleton.imu_slots().count(),
        samples: samples.into_iter().map(|(s, _)| s).collect(),
        datagrams_sent: sent.datagrams,
        send_errors: sent.errors,
        sender_late_max_ms: sent.late_max_ms,
        steady_s,
        steady_frames,
        steady_frames_expected: steady_s * FRAME_RATE_HZ * f64::from(options.garments),
        processing_p99_us: processing.map(|s| s * 1e6),
        latency_p99_ms: latency.map(|s| s * 1e3),
        rss_growth_kib_per_min: rss_growth,
        service_exit: None,
    }
}

/// Least-squares slope of `y` over `x`; `None` below three points.
fn slope(points: &[(f64, f64)]) -> Option<f64> {
    if points.len() < 3 {
        return None;
    }
    let n = points.len() as f64;
    let mean_x = points.iter().map(|p| p.0).sum::<f64>() / n;
    let mean_y = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mean_x).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mean_x) * (p.1 - mean_y)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// The service's config: N garments on loopback, nothing on stdout.
fn service_config(
    options: &SoakOptions,
    garments: SocketAddr,
    http: SocketAddr,
    recordings: &Path,
) -> String {
    let quoted = |s: &str| toml_string(s);
    let mut text = format!(
        "skeleton = {}\n\n[network]\nbind = \"{garments}\"\n\n[output]\nstdout = false\n\n\
         [http]\nbind = \"{http}\"\n\n[recording]\ndir = {}\n",
        quoted(&options.skeleton),
        quoted(&recordings.to_string_lossy()),
    );
    for id in 1..=options.garments {
        text.push_str(&format!("\n[[garments]]\nid = {id}\n"));
    }
    text
}

/// A TOML basic string.
fn toml_string(s: &str) -> String {
    serde_json::to_string(s).expect("a string serialises")
}

/// A port the OS just handed out (free a moment ago).
fn free_port(bind: impl Fn() -> std::io::Result<SocketAddr>) -> Result<u16, LabError> {
    bind()
        .map(|a| a.port())
        .map_err(|e| LabError::Soak(format!("no free loopback port: {e}")))
}

fn io_error(path: &Path, action: &'static str, source: std::io::Error) -> LabError {
    LabError::Io {
        path: path.to_path_buf(),
        action,
        source,
    }
}

/// The service under test: a `mocapd run` child process.
struct Service {
    child: Child,
    log: PathBuf,
}

impl Service {
    fn spawn(options: &SoakOptions, config: &Path, log: &Path) -> Result<Self, LabError> {
        let log_file = std::fs::File::create(log).map_err(|e| io_error(log, "create", e))?;
        let mut command = Command::new(&options.service_exe);
        command
            .arg("run")
            .arg("--config")
            .arg(config)
            .args(&options.service_args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log_file);
        // A child inherits the CPU affinity of the thread that forks it: fork from a thread
        // pinned to the service's CPU.
        let cpu = options.service_cpu;
        let child = std::thread::scope(|scope| {
            scope
                .spawn(move || {
                    if let Some(cpu) = cpu {
                        pin_to(&[cpu])?;
                    }
                    command.spawn().map_err(|e| {
                        LabError::Soak(format!(
                            "cannot start {}: {e}",
                            options.service_exe.display()
                        ))
                    })
                })
                .join()
                .map_err(|_| LabError::Soak("spawning the service panicked".into()))?
        })?;
        Ok(Self {
            child,
            log: log.to_path_buf(),
        })
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Wait until `/health` answers (the service has bound its sockets).
    fn wait_ready(&mut self, http: SocketAddr) -> Result<(), LabError> {
        let deadline = Instant::now() + Duration::from_secs(20);
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Err(LabError::Soak(format!(
                    "mocapd run exited ({status}) before it was ready: {}",
                    self.last_log_line()
                )));
            }
            if http_get(http, "/health").is_ok() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        Err(LabError::Soak(format!(
            "mocapd run did not answer /health within 20 s: {}",
            self.last_log_line()
        )))
    }

    fn last_log_line(&self) -> String {
        std::fs::read_to_string(&self.log)
            .ok()
            .and_then(|t| t.lines().last().map(str::to_string))
            .unwrap_or_default()
    }

    /// SIGTERM, then wait (SIGKILL after 10 s): the exit code, `None` if killed.
    fn stop(&mut self) -> Option<i32> {
        let pid = rustix::process::Pid::from_raw(self.child.id() as i32);
        if let Some(pid) = pid {
            let _ = rustix::process::kill_process(pid, rustix::process::Signal::TERM);
        }
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.child.try_wait() {
                return status.code();
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        self.child.wait().ok().and_then(|s| s.code())
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Pin the calling thread to `cpus`.
fn pin_to(cpus: &[usize]) -> Result<(), LabError> {
    let mut set = rustix::thread::CpuSet::new();
    for &cpu in cpus {
        if cpu >= rustix::thread::CpuSet::MAX_CPU {
            return Err(LabError::Soak(format!("no CPU {cpu}")));
        }
        set.set(cpu);
    }
    rustix::thread::sched_setaffinity(None, &set)
        .map_err(|e| LabError::Soak(format!("cannot pin to CPU {cpus:?}: {e}")))
}

/// Pin the calling thread to every CPU it may use but `cpu`, if there is another.
fn pin_away_from(cpu: Option<usize>) -> Result<(), LabError> {
    let Some(cpu) = cpu else { return Ok(()) };
    let allowed = rustix::thread::sched_getaffinity(None)
        .map_err(|e| LabError::Soak(format!("cannot read the CPU affinity: {e}")))?;
    let others: Vec<usize> = (0..rustix::thread::CpuSet::MAX_CPU)
        .filter(|&c| c != cpu && allowed.is_set(c))
        .collect();
    if others.is_empty() {
        return Ok(());
    }
    pin_to(&others)
}

/// One simulated garment, run ahead into `queue` as (offset from the trial's epoch, bytes).
fn start_garment(
    options: &SoakOptions,
    skeleton: &Skeleton,
    id: u16,
    queue: SyncSender<(u64, Vec<u8>)>,
    ready: Arc<AtomicUsize>,
) -> std::thread::JoinHandle<Result<(), LabError>> {
    let subject = Subject::generate(u32::from(id - 1) % 12 + 1, 0);
    let seed = options.seed.wrapping_add(u64::from(id));
    let motion =
        MotionKind::Arbitrary.build(&subject, options.seconds, skeleton.segment_count(), seed);
    let mut spec = TrialSpec::new(format!("soak-g{id}"), subject, seed, options.looseness);
    spec.garment_id = id;
    spec.sample_rate_hz = options.sample_rate_hz;
    let (skeleton, service_cpu) = (skeleton.clone(), options.service_cpu);
    std::thread::spawn(move || {
        let _ = pin_away_from(service_cpu);
        let epoch = spec.epoch_ns;
        let sim = Simulation::new(spec, &skeleton, motion);
        let mut ready = Ready(Some(ready));
        sim.map_err(|e| LabError::Soak(format!("soak garment {id}: {e}")))
            .map(|sim| {
                for event in sim {
                    let Event::Datagram(d) = event else { continue };
                    let item = (d.receive_time_ns.saturating_sub(epoch), d.bytes);
                    let sent = match queue.try_send(item) {
                        Ok(()) => Ok(()),
                        Err(TrySendError::Full(item)) => {
                            ready.mark();
                            queue.send(item).map_err(|_| ())
                        }
                        Err(TrySendError::Disconnected(_)) => Err(()),
                    };
                    if sent.is_err() {
                        break; // the sender stopped
                    }
                }
            })
    })
}

/// Counts a simulator as ready once: when its queue first fills, or when it ends however it
/// ends (a panic included), so the soak's clock never waits on a simulator that is gone.
struct Ready(Option<Arc<AtomicUsize>>);

impl Ready {
    fn mark(&mut self) {
        if let Some(count) = self.0.take() {
            count.fetch_add(1, Ordering::Relaxed);
        }
    }
}

impl Drop for Ready {
    fn drop(&mut self) {
        self.mark();
    }
}

/// What the sender did.
struct Sent {
    datagrams: u64,
    errors: u64,
    late_max_ms: f64,
    /// When the last datagram was due, s after the start.
    last_due_s: f64,
}

/// Send the garments' datagrams, merged in time order, each when it is due.
fn send_paced(
    queues: Vec<Receiver<(u64, Vec<u8>)>>,
    target: SocketAddr,
    should_stop: impl Fn() -> bool,
) -> Result<Sent, LabError> {
    let socket = UdpSocket::bind("127.0.0.1:0")
        .map_err(|e| LabError::Soak(format!("soak sender socket: {e}")))?;
    // The next datagram of every garment, earliest first.
    let mut heads = BinaryHeap::new();
    for (garment, queue) in queues.iter().enumerate() {
        if let Ok((due, bytes)) = queue.recv() {
            heads.push(std::cmp::Reverse((due, garment, bytes)));
        }
    }
    let start = Instant::now();
    let mut sent = Sent {
        datagrams: 0,
        errors: 0,
        late_max_ms: 0.0,
        last_due_s: 0.0,
    };
    while let Some(std::cmp::Reverse((due_ns, garment, bytes))) = heads.pop() {
        if should_stop() {
            break;
        }
        let due = start + Duration::from_nanos(due_ns);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        } else {
            sent.late_max_ms = sent.late_max_ms.max((now - due).as_secs_f64() * 1e3);
        }
        match socket.send_to(&bytes, target) {
            Ok(_) => sent.datagrams += 1,
            Err(_) => sent.errors += 1,
        }
        sent.last_due_s = due_ns as f64 * 1e-9;
        if let Ok((due, bytes)) = queues[garment].recv() {
            heads.push(std::cmp::Reverse((due, garment, bytes)));
        }
    }
    Ok(sent)
}

/// A cumulative Prometheus histogram: (upper bound, count) per bucket, `+Inf` last.
#[derive(Debug, Clone, Default, PartialEq)]
struct Buckets(Vec<(f64, u64)>);

impl Buckets {
    /// The observations since `earlier`.
    fn since(&self, earlier: &Buckets) -> Buckets {
        Buckets(
            self.0
                .iter()
                .map(|&(le, n)| {
                    let before = earlier.0.iter().find(|b| b.0 == le).map_or(0, |b| b.1);
                    (le, n.saturating_sub(before))
                })
                .collect(),
        )
    }

    /// The `q` quantile, linear within its bucket (as Prometheus' `histogram_quantile`);
    /// `None` without observations; the largest finite bound if it lies in `+Inf`.
    fn quantile(&self, q: f64) -> Option<f64> {
        let total = self.0.last()?.1;
        if total == 0 {
            return None;
        }
        let rank = q * total as f64;
        let (mut lower, mut below) = (0.0, 0u64);
        for &(le, count) in &self.0 {
            if count as f64 >= rank {
                if le.is_infinite() {
                    return Some(lower);
                }
                let inside = (count - below) as f64;
                let fraction = if inside > 0.0 {
                    (rank - below as f64) / inside
                } else {
                    1.0
                };
                return Some(lower + (le - lower) * fraction);
            }
            (lower, below) = (le, count);
        }
        Some(lower)
    }
}

/// The two histograms a sample keeps for the steady-window quantiles.
#[derive(Debug, Clone, Default, PartialEq)]
struct Histograms {
    processing: Buckets,
    latency: Buckets,
}

/// One scrape of the service.
struct Scrape {
    metrics: BTreeMap<String, f64>,
    histograms: Histograms,
    rss_kib: u64,
    kernel_dropped: u64,
}

impl Scrape {
    fn take(http: SocketAddr, pid: u32, udp_port: u16) -> Result<Scrape, LabError> {
        let body = http_get(http, "/metrics")
            .map_err(|e| LabError::Soak(format!("scraping /metrics: {e}")))?;
        let metrics = parse_metrics(&body);
        let histogram = |name: &str| {
            let prefix = format!("{name}_bucket{{le=\"");
            let mut buckets: Vec<(f64, u64)> = metrics
                .iter()
                .filter_map(|(key, &value)| {
                    let le = key.strip_prefix(&prefix)?.strip_suffix("\"}")?;
                    let le = if le == "+Inf" {
                        f64::INFINITY
                    } else {
                        le.parse().ok()?
                    };
                    Some((le, value as u64))
                })
                .collect();
            buckets.sort_by(|a, b| a.0.total_cmp(&b.0));
            Buckets(buckets)
        };
        Ok(Scrape {
            histograms: Histograms {
                processing: histogram("mocapd_frame_processing_seconds"),
                latency: histogram("mocapd_frame_latency_seconds"),
            },
            metrics,
            rss_kib: rss_kib(pid).unwrap_or(0),
            kernel_dropped: kernel_drops(udp_port).unwrap_or(0),
        })
    }

    fn sample(&self, t_s: f64, previous: Option<&Scrape>) -> (SoakSample, Histograms) {
        let sum_of = |prefix: &str| -> f64 {
            self.metrics
                .iter()
                .filter(|(k, _)| k.as_str() == prefix || k.starts_with(&format!("{prefix}{{")))
                .map(|(_, v)| v)
                .sum()
        };
        let interval = |now: &Buckets, before: Option<&Buckets>| match before {
            Some(before) => now.since(before).quantile(0.99),
            None => now.quantile(0.99),
        };
        let sample = SoakSample {
            t_s,
            rss_kib: self.rss_kib,
            frames: sum_of("mocapd_frames_total") as u64,
            datagrams_received: sum_of("mocapd_datagrams_received_total") as u64,
            service_dropped: sum_of("mocapd_ingest_dropped_total") as u64,
            kernel_dropped: self.kernel_dropped,
            processing_p99_us: interval(
                &self.histograms.processing,
                previous.map(|p| &p.histograms.processing),
            )
            .map(|s| s * 1e6),
            latency_p99_ms: interval(
                &self.histograms.latency,
                previous.map(|p| &p.histograms.latency),
            )
            .map(|s| s * 1e3),
        };
        (sample, self.histograms.clone())
    }
}

/// Prometheus text exposition: `name{labels}` → value, comments skipped.
fn parse_metrics(body: &str) -> BTreeMap<String, f64> {
    body.lines()
        .filter(|l| !l.starts_with('#'))
        .filter_map(|line| {
            let (key, value) = line.rsplit_once(' ')?;
            Some((key.to_string(), value.parse().ok()?))
        })
        .collect()
}

/// `GET path` over HTTP/1.0 on loopback: the body of a 200 answer.
fn http_get(addr: SocketAddr, path: &str) -> std::io::Result<String> {
    let mut stream = TcpStream::connect_timeout(&addr, Duration::from_secs(2))?;
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    write!(stream, "GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n")?;
    let mut answer = String::new();
    stream.read_to_string(&mut answer)?;
    let (head, body) = answer
        .split_once("\r\n\r\n")
        .ok_or_else(|| std::io::Error::other("no HTTP header"))?;
    if !head.starts_with("HTTP/1.1 200") && !head.starts_with("HTTP/1.0 200") {
        return Err(std::io::Error::other(
            head.lines().next().unwrap_or("").to_string(),
        ));
    }
    Ok(body.to_string())
}

/// A process's resident set, KiB (`VmRSS` of `/proc/<pid>/status`).
fn rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The kernel's drop counter of the IPv4 UDP socket bound to `port` (`/proc/net/udp`, last
/// column): datagrams that found its receive buffer full.
fn kernel_drops(port: u16) -> Option<u64> {
    let table = std::fs::read_to_string("/proc/net/udp").ok()?;
    let wanted = format!(":{port:04X}");
    table.lines().skip(1).find_map(|line| {
        let fields: Vec<&str> = line.split_whitespace().collect();
        (fields.get(1)?.ends_with(&wanted))
            .then(|| fields.last()?.parse().ok())
            .flatten()
    })
}

/// The most garments the service sustains, found by doubling then bisecting.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CapacityReport {
    /// Every soak run, in order.
    pub runs: Vec<SoakReport>,
    /// The most garments a run sustained (0: not even one).
    pub sustained_garments: u16,
    /// Whether a sender that fell behind cut the search short (the figure is then a lower
    /// bound set by the load generator, not by the service).
    pub limited_by_sender: bool,
}

impl CapacityReport {
    /// Write the report as JSON.
    pub fn write_json(&self, path: &Path) -> Result<(), LabError> {
        write_json(self, path)
    }

    /// One line per run and the verdict.
    pub fn to_markdown(&self) -> String {
        let mut out = String::from(
            "| garments | frames due (%) | lost (%) | processing p99 (µs) | latency p99 (ms) | sender late (ms) | verdict |\n|---:|---:|---:|---:|---:|---:|---|\n",
        );
        for run in &self.runs {
            out.push_str(&format!(
                "| {} | {:.2} | {:.3} | {} | {} | {:.1} | {} |\n",
                run.options.garments,
                100.0 * run.frame_ratio(),
                100.0 * run.loss_ratio(),
                run.processing_p99_us
                    .map_or_else(|| "–".into(), |v| format!("{v:.0}")),
                run.latency_p99_ms
                    .map_or_else(|| "–".into(), |v| format!("{v:.1}")),
                run.sender_late_max_ms,
                if !run.sender_kept_up() {
                    "sender behind"
                } else if run.sustained() {
                    "sustained"
                } else {
                    "not sustained"
                }
            ));
        }
        out.push_str(&format!(
            "\nmost garments sustained at 30 fps: {}{}\n",
            self.sustained_garments,
            if self.limited_by_sender {
                " (at least: the load generator fell behind first)"
            } else {
                ""
            }
        ));
        out
    }
}

/// Find the most garments `options` (its `garments` ignored) sustains, up to `max`.
pub fn capacity(
    options: &SoakOptions,
    max: u16,
    stop: &AtomicBool,
    mut on_run: impl FnMut(&SoakReport),
) -> Result<CapacityReport, LabError> {
    let mut runs = Vec::new();
    let mut run = |garments: u16| -> Result<(bool, bool), LabError> {
        let report = soak(
            &SoakOptions {
                garments,
                ..options.clone()
            },
            stop,
        )?;
        on_run(&report);
        let verdict = (report.sustained(), report.sender_kept_up());
        runs.push(report);
        Ok(verdict)
    };
    let (mut good, mut bad) = (0u16, None);
    let mut limited = false;
    let mut n = 1u16;
    while n <= max && !stop.load(Ordering::Relaxed) {
        let (ok, sender_ok) = run(n)?;
        if !sender_ok {
            limited = true;
            break;
        }
        if !ok {
            bad = Some(n);
            break;
        }
        good = n;
        n = n.saturating_mul(2).min(max.max(n + 1));
        if good == max {
            break;
        }
    }
    if let Some(mut high) = bad {
        while high - good > 1 && !stop.load(Ordering::Relaxed) {
            let middle = good + (high - good) / 2;
            let (ok, sender_ok) = run(middle)?;
            if !sender_ok {
                limited = true;
                break;
            }
            if ok {
                good = middle;
            } else {
                high = middle;
            }
        }
    }
    Ok(CapacityReport {
        runs,
        sustained_garments: good,
        limited_by_sender: limited,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn buckets(counts: &[(f64, u64)]) -> Buckets {
        Buckets(counts.to_vec())
    }

    #[test]
    fn a_quantile_interpolates_within_its_bucket_as_prometheus_does() {
        // 100 observations: 50 in (0, 1], 40 in (1, 2], 10 in (2, 4].
        let h = buckets(&[(1.0, 50), (2.0, 90), (4.0, 100), (f64::INFINITY, 100)]);
        assert_eq!(h.quantile(0.5), Some(1.0));
        assert!((h.quantile(0.7).unwrap() - 1.5).abs() < 1e-12);
        assert!((h.quantile(0.95).unwrap() - 3.0).abs() < 1e-12);
        assert_eq!(
            buckets(&[(1.0, 0), (f64::INFINITY, 0)]).quantile(0.99),
            None
        );
        // Beyond the largest bound: that bound.
        let over = buckets(&[(1.0, 1), (f64::INFINITY, 100)]);
        assert_eq!(over.quantile(0.99), Some(1.0));
    }

    #[test]
    fn an_interval_histogram_is_the_difference_of_two_scrapes() {
        let before = buckets(&[(1.0, 10), (2.0, 20), (f64::INFINITY, 20)]);
        let after = buckets(&[(1.0, 10), (2.0, 120), (f64::INFINITY, 120)]);
        let between = after.since(&before);
        assert_eq!(
            between,
            buckets(&[(1.0, 0), (2.0, 100), (f64::INFINITY, 100)])
        );
        assert!(between.quantile(0.5).unwrap() > 1.0);
    }

    #[test]
    fn metrics_text_parses_to_labelled_values() {
        let text = "# HELP x y\nmocapd_frames_total{garment=\"1\"} 118\nmocapd_datagrams_received_total 985\nmocapd_frame_processing_seconds_bucket{le=\"+Inf\"} 118\n";
        let m = parse_metrics(text);
        assert_eq!(m["mocapd_frames_total{garment=\"1\"}"], 118.0);
        assert_eq!(m["mocapd_datagrams_received_total"], 985.0);
        assert_eq!(m.len(), 3);
    }

    #[test]
    fn the_slope_of_a_line_is_its_gradient() {
        let points: Vec<(f64, f64)> = (0..10)
            .map(|i| (f64::from(i), 3.0 * f64::from(i) + 7.0))
            .collect();
        assert!((slope(&points).unwrap() - 3.0).abs() < 1e-12);
        assert_eq!(slope(&points[..2]), None);
    }

    #[test]
    fn the_kernel_drop_counter_is_read_for_our_own_socket() {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        let port = socket.local_addr().unwrap().port();
        assert_eq!(kernel_drops(port), Some(0));
    }

    #[test]
    fn the_service_config_lists_every_garment_and_parses() {
        let options = SoakOptions {
            service_exe: PathBuf::from("mocapd"),
            garments: 3,
            seconds: 1.0,
            skeleton: "default_13_2imu".into(),
            sample_rate_hz: 200.0,
            looseness: Looseness::Loose,
            service_args: Vec::new(),
            service_cpu: None,
            sample_every_s: 1.0,
            seed: 1,
        };
        let text = service_config(
            &options,
            "127.0.0.1:1".parse().unwrap(),
            "127.0.0.1:2".parse().unwrap(),
            Path::new("/tmp/a \"quoted\" dir"),
        );
        let config = mocap_service::Config::parse(&text, Path::new("soak.toml")).unwrap();
        assert_eq!(config.garments.len(), 3);
        assert_eq!(config.skeleton, "default_13_2imu");
        assert_eq!(config.recording.dir, Path::new("/tmp/a \"quoted\" dir"));
        assert!(!config.output.stdout);
    }
}
