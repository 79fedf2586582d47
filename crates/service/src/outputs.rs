//! The joint-angle outputs of `[output]` (docs/output.md): JSON lines on stdout and/or a
//! file, one JSON datagram per frame to UDP targets, one VMC bundle per frame
//! ([`crate::vmc`]), VRChat OSC trackers ([`crate::vrchat`]), a Foxglove WebSocket server
//! ([`crate::foxglove`]), frames and a status to an MQTT broker ([`crate::mqtt`]). Each
//! is a [`Sink`] on its own
//! [`OutputWorker`] thread, so a stalled terminal, a slow disk or a dead UDP target never
//! holds up the frame loop.

use std::io::Write;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use crate::config::OutputConfig;
use crate::sink::{OutputFrame, OutputWorker, Sink};

/// Frames each output may hold before new ones are dropped for it (about 8 s at 30 fps).
pub const OUTPUT_QUEUE_FRAMES: usize = 256;

/// How often the JSON-lines file is flushed, so a crash loses at most about this much.
const FILE_FLUSH_INTERVAL: Duration = Duration::from_secs(1);

/// JSON lines on stdout, flushed after each frame (a pipe reader sees every frame at once).
struct StdoutSink;

impl Sink for StdoutSink {
    fn name(&self) -> &'static str {
        "stdout"
    }

    fn send(&mut self, frame: &OutputFrame) -> Result<(), String> {
        let mut out = std::io::stdout().lock();
        writeln!(out, "{}", frame.joints.to_json())
            .and_then(|()| out.flush())
            .map_err(|e| format!("stdout: {e}"))
    }
}

/// JSON lines appended to a file.
struct JsonlSink {
    file: std::io::BufWriter<std::fs::File>,
    flushed: Instant,
}

impl Sink for JsonlSink {
    fn name(&self) -> &'static str {
        "jsonl"
    }

    fn send(&mut self, frame: &OutputFrame) -> Result<(), String> {
        writeln!(self.file, "{}", frame.joints.to_json())
            .map_err(|e| format!("JSONL file: {e}"))?;
        if self.flushed.elapsed() >= FILE_FLUSH_INTERVAL {
            self.flushed = Instant::now();
            self.file.flush().map_err(|e| format!("JSONL file: {e}"))?;
        }
        Ok(())
    }

    fn finish(&mut self) -> Result<(), String> {
        self.file.flush().map_err(|e| format!("JSONL file: {e}"))
    }
}

/// One JSON datagram per frame to every target.
struct UdpSink {
    socket: UdpSocket,
    targets: Vec<SocketAddr>,
}

impl Sink for UdpSink {
    fn name(&self) -> &'static str {
        "udp"
    }

    fn send(&mut self, frame: &OutputFrame) -> Result<(), String> {
        let line = frame.joints.to_json();
        let mut failed = Vec::new();
        for target in &self.targets {
            // Every target gets its datagram even when another one is down.
            if let Err(e) = self.socket.send_to(line.as_bytes(), target) {
                failed.push(format!("{target}: {e}"));
            }
        }
        if failed.is_empty() {
            Ok(())
        } else {
            Err(format!("UDP output: {}", failed.join("; ")))
        }
    }
}

/// Open the outputs of `[output]`, each on its own worker thread.
pub fn open(output: &OutputConfig) -> Result<Vec<OutputWorker>, String> {
    let mut sinks: Vec<Box<dyn Sink>> = Vec::new();
    if output.stdout {
        sinks.push(Box::new(StdoutSink));
    }
    if let Some(path) = &output.jsonl {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(|e| format!("cannot open {}: {e}", path.display()))?;
        sinks.push(Box::new(JsonlSink {
            file: std::io::BufWriter::new(file),
            flushed: Instant::now(),
        }));
    }
    if !output.udp_targets.is_empty() {
        let socket = UdpSocket::bind(("0.0.0.0", 0))
            .map_err(|e| format!("cannot open the UDP output socket: {e}"))?;
        // A full socket buffer drops the datagram (counted) rather than stall the worker.
        socket
            .set_nonblocking(true)
            .map_err(|e| format!("UDP output socket: {e}"))?;
        sinks.push(Box::new(UdpSink {
            socket,
            targets: output.udp_targets.clone(),
        }));
    }
    if let Some(target) = output.vmc {
        let sink = crate::vmc::VmcSink::new(target)
            .map_err(|e| format!("cannot open the VMC output socket: {e}"))?;
        sinks.push(Box::new(sink));
    }
    if let Some(target) = output.vrchat.target {
        let sink = crate::vrchat::VrchatSink::new(
            target,
            output.vrchat.trackers.clone(),
            output.vrchat.user_height_m,
        )
        .map_err(|e| format!("cannot open the VRChat output socket: {e}"))?;
        sinks.push(Box::new(sink));
    }
    if let Some(listen) = output.foxglove.listen {
        sinks.push(Box::new(crate::foxglove::FoxgloveSink::start(listen)?));
    }
    if let Some(sink) = crate::mqtt::MqttSink::start(&output.mqtt)? {
        sinks.push(Box::new(sink));
    }
    sinks
        .into_iter()
        .map(|sink| {
            let name = sink.name();
            OutputWorker::spawn(sink, OUTPUT_QUEUE_FRAMES)
                .map_err(|e| format!("cannot start the {name} output: {e}"))
        })
        .collect()
}
