//! The MQTT output against a real broker: a private mosquitto per test (Debian's package;
//! scripts/test-all.sh installs it as root; skipped with a notice where it is missing, a
//! failure under CI=true) and mosquitto_sub as the independent subscriber. A simulated
//! garment streams into the in-process service; the subscriber gets every frame the service
//! emitted, in order, on `mocapd/<hub>/1/joints`, and the retained status is online while it
//! runs and offline after a clean stop. With the broker killed and restarted mid-stream the
//! service keeps its 30 fps, the output counts the frames it could not send, and frames reach
//! a subscriber again within a few seconds of the restart.

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::api_support::{get, loopback_config, metric, pace, real_time, start_baseline, trial};

/// mosquitto, mosquitto_sub and mosquitto_pub, when installed.
struct Tools {
    broker: PathBuf,
    sub: PathBuf,
    publish: PathBuf,
}

fn find(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin".into(), "/usr/bin".into()])
        .map(|dir| dir.join(name))
        .find(|p| p.is_file())
}

/// The tools, or `None` (with a notice) where they are missing; under CI=true a failure.
fn tools() -> Option<Tools> {
    let found = (|| {
        Some(Tools {
            broker: find("mosquitto")?,
            sub: find("mosquitto_sub")?,
            publish: find("mosquitto_pub")?,
        })
    })();
    if found.is_none() {
        let message = "mosquitto and mosquitto-clients not found (apt-get install mosquitto mosquitto-clients; scripts/test-all.sh does it as root)";
        assert!(!mocap_testdata::in_ci(), "{message}; CI=true requires them");
        eprintln!("SKIPPED: {message}");
    }
    found
}

/// A private broker on a loopback port, killed when dropped.
struct Broker {
    path: PathBuf,
    config: PathBuf,
    port: u16,
    child: Option<Child>,
}

impl Broker {
    fn start(tools: &Tools, dir: &std::path::Path) -> Self {
        let port = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let config = dir.join("mosquitto.conf");
        // Loopback only, anonymous clients allowed there, nothing persisted: a restart
        // forgets the retained messages, as a crashed broker without persistence would.
        std::fs::write(
            &config,
            format!("listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n"),
        )
        .unwrap();
        let mut broker = Self {
            path: tools.broker.clone(),
            config,
            port,
            child: None,
        };
        broker.restart();
        broker
    }

    fn url(&self) -> String {
        format!("mqtt://127.0.0.1:{}", self.port)
    }

    /// Start it (again, on the same port) and wait until it accepts connections.
    fn restart(&mut self) {
        assert!(self.child.is_none());
        let child = Command::new(&self.path)
            .arg("-c")
            .arg(&self.config)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        self.child = Some(child);
        let deadline = Instant::now() + Duration::from_secs(5);
        while TcpStream::connect(("127.0.0.1", self.port)).is_err() {
            assert!(Instant::now() < deadline, "mosquitto did not start");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Kill it without a goodbye (SIGKILL), as a crash would.
    fn kill(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        self.kill();
    }
}

/// One message: when it arrived, its topic and payload.
#[derive(Debug, Clone)]
struct Message {
    at: Instant,
    topic: String,
    payload: String,
}

/// mosquitto_sub on `mocapd/#`, collecting what it prints; killed when dropped.
struct Subscriber {
    child: Child,
    messages: Arc<Mutex<Vec<Message>>>,
}

impl Subscriber {
    /// Subscribed: returns once it has received a probe published after it started.
    fn start(tools: &Tools, port: u16) -> Self {
        let mut child = Command::new(&tools.sub)
            .args(["-h", "127.0.0.1", "-p", &port.to_string()])
            .args(["-t", "mocapd/#", "-v"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let messages = Arc::new(Mutex::new(Vec::new()));
        let stdout = child.stdout.take().unwrap();
        std::thread::spawn({
            let messages = Arc::clone(&messages);
            move || {
                for line in BufReader::new(stdout).lines() {
                    let Ok(line) = line else { break };
                    let (topic, payload) = line.split_once(' ').unwrap_or((&line, ""));
                    messages.lock().unwrap().push(Message {
                        at: Instant::now(),
                        topic: topic.to_owned(),
                        payload: payload.to_owned(),
                    });
                }
            }
        });
        let subscriber = Self { child, messages };
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let probe = Command::new(&tools.publish)
                .args(["-h", "127.0.0.1", "-p", &port.to_string()])
                .args(["-t", "mocapd/probe", "-m", "probe"])
                .status()
                .unwrap();
            assert!(probe.success(), "mosquitto_pub failed");
            std::thread::sleep(Duration::from_millis(100));
            if subscriber
                .messages()
                .iter()
                .any(|m| m.topic == "mocapd/probe")
            {
                return subscriber;
            }
            assert!(Instant::now() < deadline, "mosquitto_sub never subscribed");
        }
    }

    fn messages(&self) -> Vec<Message> {
        self.messages.lock().unwrap().clone()
    }

    /// The frames received on `topic`: (arrival, frame number, the JSON).
    fn frames(&self, topic: &str) -> Vec<(Instant, u64, serde_json::Value)> {
        self.messages()
            .into_iter()
            .filter(|m| m.topic == topic)
            .map(|m| {
                let json: serde_json::Value = serde_json::from_str(&m.payload)
                    .unwrap_or_else(|e| panic!("{e}: {}", m.payload));
                (m.at, json["frame"].as_u64().unwrap(), json)
            })
            .collect()
    }
}

impl Drop for Subscriber {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The retained message on `topic` as a new subscriber gets it first (5 s at most).
fn retained(tools: &Tools, port: u16, topic: &str) -> serde_json::Value {
    let out = Command::new(&tools.sub)
        .args(["-h", "127.0.0.1", "-p", &port.to_string()])
        .args(["-t", topic, "-C", "1", "-W", "5"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text:?} on {topic}"))
}

/// The mqtt output's counters in `/metrics`: sent, dropped, errors.
fn mqtt_counters(http: SocketAddr) -> (f64, f64, f64) {
    let text = get(http, "/metrics").body;
    let counter = |name: &str| {
        metric(&text, &format!("mocapd_{name}_total{{output=\"mqtt\"}}"))
            .unwrap_or_else(|| panic!("mocapd_{name}_total for mqtt in\n{text}"))
    };
    (
        counter("output_frames_sent"),
        counter("output_frames_dropped"),
        counter("output_errors"),
    )
}

fn frames_total(http: SocketAddr) -> f64 {
    metric(
        &get(http, "/metrics").body,
        "mocapd_frames_total{garment=\"1\"}",
    )
    .unwrap_or(0.0)
}

/// Stop the service: the frames it emitted for garment 1 and the mqtt output's counters.
fn stop(running: crate::service_support::Running) -> (u64, mocap_service::SinkStats) {
    let summary = running.stop();
    let stats = summary
        .outputs
        .iter()
        .find(|(n, _)| *n == "mqtt")
        .unwrap()
        .1;
    (summary.garments[&1].frames, stats)
}

/// Frame numbers that follow one another.
fn assert_consecutive(numbers: &[u64], what: &str) {
    assert!(
        numbers.windows(2).all(|w| w[1] == w[0] + 1),
        "{what}: not consecutive: {numbers:?}"
    );
}

#[test]
fn a_subscriber_gets_every_frame_in_order_and_the_hub_status() {
    let Some(tools) = tools() else { return };
    let _serial = real_time();
    let dir = crate::api_support::temp_dir("mqtt-order");
    let broker = Broker::start(&tools, &dir);
    let subscriber = Subscriber::start(&tools, broker.port);
    let hub = "studio-a";
    let mut config = loopback_config(&dir);
    config.output.mqtt.url = Some(broker.url());
    config.output.mqtt.hub = Some(hub.into());
    let (running, target, http) = start_baseline(config);

    pace(trial(1, 3, 3.0), target, |bytes| vec![bytes]);
    // The garment is heard: the retained status says so.
    let status = retained(&tools, broker.port, &format!("mocapd/{hub}/status"));
    assert_eq!(status["state"], "online", "{status}");
    assert_eq!(status["hub"], hub, "{status}");
    assert_eq!(status["version"], env!("CARGO_PKG_VERSION"), "{status}");
    assert_eq!(status["garments"], serde_json::json!([1]), "{status}");
    let (sent, dropped, errors) = mqtt_counters(http);
    let (emitted, stats) = stop(running);
    assert!(emitted >= 150, "{emitted} frames");
    assert_eq!(
        (stats.sent, stats.dropped, stats.errors),
        (emitted, 0, 0),
        "every frame published"
    );
    assert!(sent > 0.0 && sent <= emitted as f64, "/metrics sent {sent}");
    assert_eq!((dropped, errors), (0.0, 0.0));

    // Wait for the last frames and the offline status to arrive.
    let topic = format!("mocapd/{hub}/1/joints");
    let status_topic = format!("mocapd/{hub}/status");
    let offline_seen = || {
        subscriber
            .messages()
            .iter()
            .any(|m| m.topic == status_topic && m.payload.contains("\"offline\""))
    };
    let deadline = Instant::now() + Duration::from_secs(5);
    while ((subscriber.frames(&topic).len() as u64) < emitted || !offline_seen())
        && Instant::now() < deadline
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    let frames = subscriber.frames(&topic);
    let numbers: Vec<u64> = frames.iter().map(|f| f.1).collect();
    eprintln!(
        "mqtt: {} frames emitted, {} received ({}..={})",
        emitted,
        numbers.len(),
        numbers[0],
        numbers[numbers.len() - 1]
    );
    assert_eq!(numbers.len() as u64, emitted, "every frame received");
    assert_consecutive(&numbers, "received");
    // The payload is the JSON line of the other outputs.
    let (_, _, first) = &frames[0];
    assert_eq!(first["garment"], 1);
    assert!(first["joints"].as_array().is_some_and(|j| !j.is_empty()));
    // The subscriber saw online first and offline last; a new one gets the retained offline.
    let statuses: Vec<serde_json::Value> = subscriber
        .messages()
        .iter()
        .filter(|m| m.topic == status_topic)
        .map(|m| serde_json::from_str(&m.payload).unwrap())
        .collect();
    assert_eq!(statuses.first().unwrap()["state"], "online", "{statuses:?}");
    assert_eq!(statuses.last().unwrap()["state"], "offline", "{statuses:?}");
    let status = retained(&tools, broker.port, &format!("mocapd/{hub}/status"));
    assert_eq!(status["state"], "offline", "{status}");
    assert_eq!(status["reason"], "stopped", "{status}");
}

#[test]
fn the_frame_rate_holds_while_the_broker_is_killed_and_restarted() {
    let Some(tools) = tools() else { return };
    let _serial = real_time();
    let dir = crate::api_support::temp_dir("mqtt-restart");
    let mut broker = Broker::start(&tools, &dir);
    let first = Subscriber::start(&tools, broker.port);
    let hub = "studio-b";
    let topic = format!("mocapd/{hub}/1/joints");
    let mut config = loopback_config(&dir);
    config.output.mqtt.url = Some(broker.url());
    config.output.mqtt.hub = Some(hub.into());
    let (running, target, http) = start_baseline(config);
    // 1 s lead-in, 3 s calibration hold, 9 s of motion.
    let streamer = std::thread::spawn(move || pace(trial(1, 5, 9.0), target, |b| vec![b]));

    // Frames flow to the first subscriber.
    let deadline = Instant::now() + Duration::from_secs(10);
    while first.frames(&topic).len() < 60 {
        assert!(Instant::now() < deadline, "no frames before the kill");
        std::thread::sleep(Duration::from_millis(50));
    }
    broker.kill();
    let killed = Instant::now();
    let frames_at_kill = frames_total(http);
    // mosquitto_sub would reconnect to the restarted broker: what it got before is enough.
    let before: Vec<u64> = first.frames(&topic).iter().map(|f| f.1).collect();
    drop(first);
    std::thread::sleep(Duration::from_secs(3));
    let down_s = killed.elapsed().as_secs_f64();
    let frames_down = frames_total(http) - frames_at_kill;
    let (_, dropped_down, errors_down) = mqtt_counters(http);
    broker.restart();
    let restarted = Instant::now();
    let second = Subscriber::start(&tools, broker.port);
    let deadline = Instant::now() + Duration::from_secs(12);
    let back = loop {
        if let Some(frame) = second.frames(&topic).first() {
            break frame.0;
        }
        assert!(
            Instant::now() < deadline,
            "no frame within 12 s of the restart"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let reconnect_s = back.duration_since(restarted).as_secs_f64();
    streamer.join().unwrap();
    let (_, _, errors_end) = mqtt_counters(http);
    let (emitted, stats) = stop(running);

    let fps_down = frames_down / down_s;
    let after: Vec<u64> = second.frames(&topic).iter().map(|f| f.1).collect();
    eprintln!(
        "mqtt restart: {frames_down} frames in {down_s:.2} s with the broker down ({fps_down:.1} fps); \
         errors while down {errors_down}, dropped {dropped_down}; frames again {reconnect_s:.2} s after the restart; \
         emitted {emitted}, sent {}, errors {}, dropped {}; received {} before the kill, {} after the restart",
        stats.sent,
        stats.errors,
        stats.dropped,
        before.len(),
        after.len()
    );
    // The frame loop kept its pace while the output could not send.
    assert!((27.0..=33.0).contains(&fps_down), "{fps_down:.1} fps");
    assert!(errors_down > 0.0, "the lost frames are counted");
    assert!(errors_end >= errors_down);
    assert_eq!(stats.sent + stats.dropped + stats.errors, emitted);
    // About the outage's frames failed: none were held back for later.
    assert!(
        stats.errors as f64 >= frames_down * 0.9,
        "{} errors for {frames_down} frames down",
        stats.errors
    );
    assert!(reconnect_s < 5.0, "{reconnect_s:.2} s to reconnect");
    // Both subscribers saw consecutive frames; the second starts with live ones, not a
    // backlog from the outage.
    assert_consecutive(&before, "before the kill");
    assert_consecutive(&after, "after the restart");
    assert!(
        after.len() >= 60,
        "{} frames after the restart",
        after.len()
    );
    assert!(
        after[0] > before[before.len() - 1] + (frames_down as u64) / 2,
        "first frame after the restart {} vs last before {}",
        after[0],
        before[before.len() - 1]
    );
    // The restarted broker lost the retained status; the reconnection published it again,
    // and the clean stop replaced it.
    let status = retained(&tools, broker.port, &format!("mocapd/{hub}/status"));
    assert_eq!(status["state"], "offline", "{status}");
    let statuses: Vec<String> = second
        .messages()
        .iter()
        .filter(|m| m.topic == format!("mocapd/{hub}/status"))
        .map(|m| m.payload.clone())
        .collect();
    assert!(
        statuses.first().is_some_and(|s| s.contains("online")),
        "{statuses:?}"
    );
}
