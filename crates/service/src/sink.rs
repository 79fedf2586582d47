//! Where frames go after the frame loop: every output runs on its own thread behind a
//! bounded queue, so a slow or dead output (a full disk, a broker that went away, a UDP
//! target that is down) never blocks the loop that builds the frames. The loop only
//! [`OutputWorker::offer`]s each frame: when the queue is full the frame is dropped for
//! that output and counted. Each worker keeps `sent`, `dropped` and `errors` counters that
//! `/metrics` reports per output. Once a second the loop also offers the `/diagnostics`
//! message ([`DiagnosticsMessage`]) through the same queue, to the outputs that want it
//! (Foxglove); it is not a frame and is not counted.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender, TrySendError, bounded};
use mocap_kinematics::{Calibration, SegmentPose, Skeleton};
use mocap_pipeline::JointFrame;

/// One frame as every output sees it.
#[derive(Debug, Clone)]
pub struct OutputFrame {
    /// The joint angles (the deterministic record of docs/output.md; carries the garment id).
    pub joints: JointFrame,
    /// The garment's skeleton.
    pub skeleton: Arc<Skeleton>,
    /// The calibration in force, if any.
    pub calibration: Option<Arc<Calibration>>,
    /// Every segment's estimated pose (orientation in ENU and origin, m, the root drawn at
    /// a fixed height), when the head and every joint are known.
    pub segments: Option<Vec<SegmentPose>>,
    /// Hub time at which the frame left the frame loop, ns.
    pub emitted_ns: u64,
}

/// The `/diagnostics` message of the recording (docs/output.md), once a second.
#[derive(Debug, Clone)]
pub struct DiagnosticsMessage {
    /// Hub time of the message, ns.
    pub time_ns: u64,
    /// The JSON bytes, as recorded (schema `mocapd.Diagnostics`).
    pub json: Vec<u8>,
}

/// What goes through an output's queue.
enum Item {
    Frame(Arc<OutputFrame>),
    Diagnostics(Arc<DiagnosticsMessage>),
}

/// An output: what to do with each frame, on the worker's thread.
pub trait Sink: Send + 'static {
    /// Its name in logs and metric labels (`stdout`, `udp`, `vmc`, `mqtt`, …).
    fn name(&self) -> &'static str;
    /// Send one frame. An error is counted and logged (rate-limited); the worker goes on.
    fn send(&mut self, frame: &OutputFrame) -> Result<(), String>;
    /// Take the `/diagnostics` message; most outputs ignore it. Not counted as a frame: a
    /// failure is logged only.
    fn diagnostics(&mut self, _message: &DiagnosticsMessage) -> Result<(), String> {
        Ok(())
    }
    /// Called when the service stops, after the last frame.
    fn finish(&mut self) -> Result<(), String> {
        Ok(())
    }
}

/// What an output did, for `/metrics`.
#[derive(Debug, Default)]
pub struct SinkCounters {
    /// Frames the output sent.
    pub sent: AtomicU64,
    /// Frames dropped because its queue was full.
    pub dropped: AtomicU64,
    /// Frames it failed to send.
    pub errors: AtomicU64,
}

/// A snapshot of [`SinkCounters`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SinkStats {
    /// Frames sent.
    pub sent: u64,
    /// Frames dropped (queue full).
    pub dropped: u64,
    /// Frames that failed.
    pub errors: u64,
}

/// An output running on its own thread.
pub struct OutputWorker {
    name: &'static str,
    queue: Option<Sender<Item>>,
    counters: Arc<SinkCounters>,
    thread: Option<JoinHandle<()>>,
}

impl OutputWorker {
    /// Start `sink` on its own thread with room for `capacity` frames.
    pub fn spawn(sink: Box<dyn Sink>, capacity: usize) -> std::io::Result<Self> {
        let name = sink.name();
        let (queue, frames) = bounded(capacity.max(1));
        let counters = Arc::new(SinkCounters::default());
        let thread = std::thread::Builder::new()
            .name(format!("output-{name}"))
            .spawn({
                let counters = Arc::clone(&counters);
                move || {
                    // Behind a bounded queue: a slow output drops frames, never delays one.
                    mocap_recording::run_in_background();
                    run(sink, &frames, &counters)
                }
            })?;
        Ok(Self {
            name,
            queue: Some(queue),
            counters,
            thread: Some(thread),
        })
    }

    /// The output's name.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// Hand a frame over without waiting; counted as dropped when the queue is full.
    pub fn offer(&self, frame: &Arc<OutputFrame>) {
        let Some(queue) = &self.queue else { return };
        match queue.try_send(Item::Frame(Arc::clone(frame))) {
            Ok(()) => {}
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Hand the `/diagnostics` message over without waiting; when the queue is full it is
    /// skipped (the next one comes a second later) and not counted.
    pub fn offer_diagnostics(&self, message: &Arc<DiagnosticsMessage>) {
        if let Some(queue) = &self.queue {
            let _ = queue.try_send(Item::Diagnostics(Arc::clone(message)));
        }
    }

    /// Its counters now.
    pub fn stats(&self) -> SinkStats {
        SinkStats {
            sent: self.counters.sent.load(Ordering::Relaxed),
            dropped: self.counters.dropped.load(Ordering::Relaxed),
            errors: self.counters.errors.load(Ordering::Relaxed),
        }
    }

    /// Let it send what is queued, finish, and stop.
    pub fn stop(mut self) -> SinkStats {
        self.join();
        self.stats()
    }

    fn join(&mut self) {
        self.queue = None;
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl Drop for OutputWorker {
    fn drop(&mut self) {
        self.join();
    }
}

fn run(mut sink: Box<dyn Sink>, items: &Receiver<Item>, counters: &SinkCounters) {
    let mut logged_errors = 0u64;
    for item in items {
        let frame = match item {
            Item::Frame(frame) => frame,
            Item::Diagnostics(message) => {
                if let Err(error) = sink.diagnostics(&message) {
                    tracing::debug!(output = sink.name(), %error, "diagnostics not sent");
                }
                continue;
            }
        };
        match sink.send(&frame) {
            Ok(()) => {
                counters.sent.fetch_add(1, Ordering::Relaxed);
            }
            Err(error) => {
                let errors = counters.errors.fetch_add(1, Ordering::Relaxed) + 1;
                // The first error, then one in every thousand: an output that is down must
                // not flood the log at 30 lines a second.
                if errors == 1 || errors >= logged_errors + 1000 {
                    logged_errors = errors;
                    tracing::warn!(output = sink.name(), errors, %error, "output failed");
                }
            }
        }
    }
    if let Err(error) = sink.finish() {
        tracing::warn!(output = sink.name(), %error, "output did not finish cleanly");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;
    use std::time::Duration;

    struct Slow {
        seen: Arc<Mutex<Vec<u64>>>,
        fail_every: u64,
    }

    impl Sink for Slow {
        fn name(&self) -> &'static str {
            "slow"
        }
        fn send(&mut self, frame: &OutputFrame) -> Result<(), String> {
            std::thread::sleep(Duration::from_millis(5));
            if self.fail_every > 0 && frame.joints.frame.is_multiple_of(self.fail_every) {
                return Err("refused".into());
            }
            self.seen.lock().unwrap().push(frame.joints.frame);
            Ok(())
        }
    }

    fn frame(n: u64) -> Arc<OutputFrame> {
        Arc::new(OutputFrame {
            joints: JointFrame {
                frame: n,
                time_ns: n,
                garment: 1,
                estimator: "baseline".into(),
                calibrated: false,
                joints: Vec::new(),
            },
            skeleton: Arc::new(Skeleton::default_13()),
            calibration: None,
            segments: None,
            emitted_ns: n,
        })
    }

    #[test]
    fn a_slow_output_drops_and_counts_instead_of_blocking() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let worker = OutputWorker::spawn(
            Box::new(Slow {
                seen: Arc::clone(&seen),
                fail_every: 0,
            }),
            4,
        )
        .unwrap();
        for n in 1..=100 {
            worker.offer(&frame(n));
        }
        let stats = worker.stop();
        // Offers never waited: the frames that found the queue full were dropped.
        assert_eq!(stats.sent + stats.dropped, 100, "{stats:?}");
        assert!(stats.dropped > 0 && stats.sent >= 4, "{stats:?}");
        let seen = seen.lock().unwrap();
        assert!(seen.windows(2).all(|w| w[0] < w[1]), "in order: {seen:?}");
    }

    #[test]
    fn errors_are_counted_and_the_output_goes_on() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let worker = OutputWorker::spawn(
            Box::new(Slow {
                seen: Arc::clone(&seen),
                fail_every: 2,
            }),
            16,
        )
        .unwrap();
        for n in 1..=10 {
            worker.offer(&frame(n));
        }
        let stats = worker.stop();
        assert_eq!(stats.errors, 5, "{stats:?}");
        assert_eq!(stats.sent, 5, "{stats:?}");
        assert_eq!(*seen.lock().unwrap(), vec![1, 3, 5, 7, 9]);
    }
}
