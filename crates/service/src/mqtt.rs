//! The MQTT output (`[output.mqtt]`, `--mqtt mqtt://HOST:PORT`): every frame, as the JSON
//! line of the stdout output, published at QoS 0 to `mocapd/<hub>/<garment>/joints`, and a
//! retained status on `mocapd/<hub>/status` — online (with the version and the garments
//! heard) on every connection, offline on a clean stop, and offline as the connection's Last
//! Will, so the broker announces a hub that died (docs/output.md, "MQTT").
//!
//! The client is rumqttc's synchronous one: its event loop (a current-thread tokio runtime
//! that rumqttc creates) runs on a thread of this output's own, which also reconnects, after
//! [`BACKOFF_FIRST`] doubling to [`BACKOFF_MAX`]. The output's worker only ever *tries* to
//! hand a message over ([`rumqttc::Client::try_publish`]): while the broker is unreachable
//! each frame fails at once (counted as an error) and is dropped, never queued for later, so
//! a dead broker costs the frame loop nothing and a reconnected subscriber sees live frames,
//! not a backlog. Plain TCP only: rumqttc is built without TLS (`mqtts://` would be a
//! feature to add).

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crossbeam_channel::{Receiver, RecvTimeoutError, Sender};
use rumqttc::{Client, Connection, Event, LastWill, MqttOptions, Outgoing, Packet, QoS};

use crate::config::MqttConfig;
use crate::sink::{OutputFrame, Sink};

/// The broker's port when the URL names none.
pub const DEFAULT_PORT: u16 = 1883;
/// The first topic level of everything published.
pub const TOPIC_ROOT: &str = "mocapd";
/// Wait before the first reconnection attempt; it doubles after each failure.
pub const BACKOFF_FIRST: Duration = Duration::from_millis(500);
/// The longest wait between reconnection attempts.
pub const BACKOFF_MAX: Duration = Duration::from_secs(10);
/// Keep-alive interval: a broker that vanished without closing the connection is noticed
/// within about twice this.
const KEEP_ALIVE: Duration = Duration::from_secs(5);
/// Messages the client may hold for its event loop (about 2 s of one garment's frames).
const CLIENT_QUEUE: usize = 64;
/// Largest message either way, bytes (a frame of a big skeleton is a few kB).
const MAX_PACKET_BYTES: usize = 256 * 1024;
/// How long a clean stop waits for the offline status to go out and the connection to close.
const STOP_TIMEOUT: Duration = Duration::from_secs(2);

/// The broker of an `mqtt://HOST[:PORT]` URL.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Broker {
    /// Host name or IP address (an IPv6 address without its brackets).
    pub host: String,
    /// TCP port.
    pub port: u16,
}

impl std::fmt::Display for Broker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.host.contains(':') {
            write!(f, "mqtt://[{}]:{}", self.host, self.port)
        } else {
            write!(f, "mqtt://{}:{}", self.host, self.port)
        }
    }
}

/// Parse `mqtt://HOST[:PORT][/]`; the error says what is wrong.
pub fn parse_url(url: &str) -> Result<Broker, &'static str> {
    let Some((scheme, rest)) = url.split_once("://") else {
        return Err("an mqtt://HOST[:PORT] URL");
    };
    if !scheme.eq_ignore_ascii_case("mqtt") {
        return Err(
            "an mqtt://HOST[:PORT] URL (plain MQTT over TCP; mqtts://, ws:// and other schemes are not supported)",
        );
    }
    let rest = rest.strip_suffix('/').unwrap_or(rest);
    if rest.contains('@') {
        return Err(
            "an mqtt://HOST[:PORT] URL without credentials (set output.mqtt.username and password)",
        );
    }
    if rest.contains(['/', '?', '#']) {
        return Err("an mqtt://HOST[:PORT] URL without a path or query");
    }
    let (host, port) = if let Some(bracketed) = rest.strip_prefix('[') {
        let Some((host, after)) = bracketed.split_once(']') else {
            return Err("an mqtt://HOST[:PORT] URL (an IPv6 address in brackets)");
        };
        match after {
            "" => (host, None),
            _ => match after.strip_prefix(':') {
                Some(port) => (host, Some(port)),
                None => return Err("an mqtt://HOST[:PORT] URL"),
            },
        }
    } else {
        match rest.split_once(':') {
            Some((host, port)) => (host, Some(port)),
            None => (rest, None),
        }
    };
    if host.is_empty() || host.contains(char::is_whitespace) {
        return Err("an mqtt://HOST[:PORT] URL with a host");
    }
    let port = match port {
        None => DEFAULT_PORT,
        Some(port) => match port.parse::<u16>() {
            Ok(port) if port > 0 => port,
            _ => return Err("an mqtt://HOST[:PORT] URL with a port from 1 to 65535"),
        },
    };
    Ok(Broker {
        host: host.to_owned(),
        port,
    })
}

/// Whether `level` may be one topic level of our own: not empty, at most 64 characters,
/// no `/`, wildcards (`+`, `#`), control characters or spaces.
pub fn valid_topic_level(level: &str) -> bool {
    !level.is_empty()
        && level.chars().count() <= 64
        && !level
            .chars()
            .any(|c| matches!(c, '/' | '+' | '#') || c.is_control() || c.is_whitespace())
}

/// `name` as a topic level: every character but ASCII letters, digits, `-`, `_` and `.`
/// becomes `-`; empty gives `hub`.
pub fn sanitise_topic_level(name: &str) -> String {
    let level: String = name
        .chars()
        .take(64)
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '-'
            }
        })
        .collect();
    if level.is_empty() {
        "hub".into()
    } else {
        level
    }
}

/// This machine's host name as a topic level.
pub fn default_hub() -> String {
    let uname = rustix::system::uname();
    sanitise_topic_level(&uname.nodename().to_string_lossy())
}

/// The topic of a garment's frames.
pub fn joints_topic(hub: &str, garment: u16) -> String {
    format!("{TOPIC_ROOT}/{hub}/{garment}/joints")
}

/// The topic of the hub's retained status.
pub fn status_topic(hub: &str) -> String {
    format!("{TOPIC_ROOT}/{hub}/status")
}

/// What the connection thread and the worker share.
struct Shared {
    hub: String,
    connected: AtomicBool,
    stopping: AtomicBool,
    /// When the current connection was made, Unix ms.
    since_unix_ms: AtomicU64,
    /// The garments heard so far, listed in the online status.
    garments: Mutex<Vec<u16>>,
}

impl Shared {
    fn online_status(&self) -> String {
        let garments = self
            .garments
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone();
        serde_json::json!({
            "state": "online",
            "hub": self.hub,
            "version": env!("CARGO_PKG_VERSION"),
            "garments": garments,
            "joints_topic": format!("{TOPIC_ROOT}/{}/+/joints", self.hub),
            "since_unix_ms": self.since_unix_ms.load(Ordering::Acquire),
        })
        .to_string()
    }
}

/// The offline status: `reason` is `stopped` (a clean stop) or `connection lost` (the Last
/// Will, published by the broker).
fn offline_status(hub: &str, reason: &str) -> String {
    serde_json::json!({ "state": "offline", "hub": hub, "reason": reason }).to_string()
}

fn unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// The MQTT output.
pub struct MqttSink {
    client: Client,
    shared: Arc<Shared>,
    /// Per garment, its joints topic.
    topics: BTreeMap<u16, String>,
    /// Dropped to wake the connection thread from its back-off wait.
    wake: Option<Sender<()>>,
    /// Closed when the connection thread ends.
    ended: Receiver<()>,
}

impl MqttSink {
    /// Connect (in the background) to the broker of `config.url`; `None` when it has none.
    pub fn start(config: &MqttConfig) -> Result<Option<Self>, String> {
        let Some(url) = &config.url else {
            return Ok(None);
        };
        let broker = parse_url(url).map_err(|e| format!("output.mqtt.url {url}: expected {e}"))?;
        let hub = config.hub.clone().unwrap_or_else(default_hub);
        let client_id = config
            .client_id
            .clone()
            .unwrap_or_else(|| format!("mocapd-{hub}"));
        let mut options = MqttOptions::new(client_id, broker.host.clone(), broker.port);
        options
            .set_keep_alive(KEEP_ALIVE)
            .set_clean_session(true)
            .set_max_packet_size(MAX_PACKET_BYTES, MAX_PACKET_BYTES)
            .set_last_will(LastWill::new(
                status_topic(&hub),
                offline_status(&hub, "connection lost"),
                QoS::AtLeastOnce,
                true,
            ));
        if let Some(username) = &config.username {
            let password = config.password.as_ref().map_or("", |p| p.expose());
            options.set_credentials(username.clone(), password);
        }
        let shared = Arc::new(Shared {
            hub,
            connected: AtomicBool::new(false),
            stopping: AtomicBool::new(false),
            since_unix_ms: AtomicU64::new(0),
            garments: Mutex::new(Vec::new()),
        });
        let (wake, woken) = crossbeam_channel::bounded::<()>(0);
        let (end, ended) = crossbeam_channel::bounded::<()>(0);
        let (hand_over, client) = crossbeam_channel::bounded(1);
        // The client and its event loop (with rumqttc's own runtime) are made on the
        // connection thread, so the runtime is created and dropped there and never on the
        // caller's, which may be async.
        std::thread::Builder::new()
            .name("mqtt-connection".into())
            .spawn({
                let shared = Arc::clone(&shared);
                let broker = broker.clone();
                move || {
                    let (client, connection) = Client::new(options, CLIENT_QUEUE);
                    if hand_over.send(client.clone()).is_ok() {
                        keep_connected(connection, &client, &shared, &broker, &woken);
                    }
                    drop(end);
                }
            })
            .map_err(|e| format!("cannot start the MQTT connection thread: {e}"))?;
        let client = client
            .recv()
            .map_err(|_| "the MQTT connection thread ended at once".to_owned())?;
        tracing::info!(
            %broker,
            "MQTT output: frames on {TOPIC_ROOT}/{}/<garment>/joints",
            shared.hub
        );
        Ok(Some(Self {
            client,
            shared,
            topics: BTreeMap::new(),
            wake: Some(wake),
            ended,
        }))
    }

    /// The hub's name in the topics.
    pub fn hub(&self) -> &str {
        &self.shared.hub
    }
}

/// The connection thread: drive the event loop, publish the online status on every
/// connection, wait with back-off after every failure, until the sink stops.
fn keep_connected(
    mut connection: Connection,
    client: &Client,
    shared: &Shared,
    broker: &Broker,
    woken: &Receiver<()>,
) {
    let mut backoff = BACKOFF_FIRST;
    let mut failures = 0u64;
    loop {
        let Ok(event) = connection.recv() else { break };
        match event {
            Ok(Event::Incoming(Packet::ConnAck(_))) => {
                if shared.stopping.load(Ordering::Acquire) {
                    break;
                }
                shared.since_unix_ms.store(unix_ms(), Ordering::Release);
                shared.connected.store(true, Ordering::Release);
                backoff = BACKOFF_FIRST;
                failures = 0;
                tracing::info!(%broker, "MQTT output connected");
                if let Err(error) = client.try_publish(
                    status_topic(&shared.hub),
                    QoS::AtLeastOnce,
                    true,
                    shared.online_status(),
                ) {
                    tracing::warn!(%error, "MQTT output: the online status was not sent");
                }
            }
            Ok(Event::Outgoing(Outgoing::Disconnect)) => break,
            Ok(_) => {}
            Err(error) => {
                let was_connected = shared.connected.swap(false, Ordering::AcqRel);
                if shared.stopping.load(Ordering::Acquire) {
                    break;
                }
                failures += 1;
                // The loss, then the first failed attempt, then one in a hundred.
                if was_connected {
                    tracing::warn!(%broker, %error, "MQTT output lost the broker; frames are dropped until it is back");
                } else if failures == 1 || failures.is_multiple_of(100) {
                    tracing::warn!(%broker, %error, failures, "MQTT output cannot reach the broker; retrying");
                }
                match woken.recv_timeout(backoff) {
                    Err(RecvTimeoutError::Timeout) => {}
                    Ok(()) | Err(RecvTimeoutError::Disconnected) => break,
                }
                backoff = (backoff * 2).min(BACKOFF_MAX);
            }
        }
    }
    shared.connected.store(false, Ordering::Release);
}

impl Sink for MqttSink {
    fn name(&self) -> &'static str {
        "mqtt"
    }

    fn send(&mut self, frame: &OutputFrame) -> Result<(), String> {
        let garment = frame.joints.garment;
        if !self.topics.contains_key(&garment) {
            self.topics
                .insert(garment, joints_topic(&self.shared.hub, garment));
            let mut garments = self
                .shared
                .garments
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            garments.push(garment);
            garments.sort_unstable();
            drop(garments);
            // The status lists the new garment; on a reconnection it is sent anyway.
            if self.shared.connected.load(Ordering::Acquire) {
                let _ = self.client.try_publish(
                    status_topic(&self.shared.hub),
                    QoS::AtLeastOnce,
                    true,
                    self.shared.online_status(),
                );
            }
        }
        if !self.shared.connected.load(Ordering::Acquire) {
            return Err("MQTT: not connected to the broker; frame dropped".into());
        }
        self.client
            .try_publish(
                &self.topics[&garment],
                QoS::AtMostOnce,
                false,
                frame.joints.to_json(),
            )
            .map_err(|_| "MQTT: the client's queue is full; frame dropped".to_owned())
    }

    fn finish(&mut self) -> Result<(), String> {
        self.shared.stopping.store(true, Ordering::Release);
        let mut result = Ok(());
        let connected = self.shared.connected.load(Ordering::Acquire);
        if connected {
            // Queued behind the last frames, then a clean DISCONNECT (which discards the
            // Last Will): subscribers see `stopped`, not `connection lost`.
            result = self
                .client
                .try_publish(
                    status_topic(&self.shared.hub),
                    QoS::AtLeastOnce,
                    true,
                    offline_status(&self.shared.hub, "stopped"),
                )
                .and_then(|()| self.client.try_disconnect())
                .map_err(|_| "MQTT: the offline status could not be queued".to_owned());
        }
        self.wake = None;
        match self.ended.recv_timeout(STOP_TIMEOUT) {
            // Not connected, the thread may be waiting on a connection attempt (at most
            // rumqttc's connection timeout); it ends on its own.
            Err(RecvTimeoutError::Timeout) if connected => {
                result.and(Err("MQTT: the connection did not close in time".into()))
            }
            _ => result,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_name_a_broker_or_say_what_is_wrong() {
        let broker = |host: &str, port| Broker {
            host: host.into(),
            port,
        };
        assert_eq!(
            parse_url("mqtt://127.0.0.1:1884"),
            Ok(broker("127.0.0.1", 1884))
        );
        assert_eq!(
            parse_url("mqtt://broker.local"),
            Ok(broker("broker.local", 1883))
        );
        assert_eq!(parse_url("MQTT://b:1/"), Ok(broker("b", 1)));
        assert_eq!(parse_url("mqtt://[::1]:1885"), Ok(broker("::1", 1885)));
        assert_eq!(parse_url("mqtt://[::1]"), Ok(broker("::1", 1883)));
        assert_eq!(broker("::1", 1885).to_string(), "mqtt://[::1]:1885");
        for bad in [
            "http://x",
            "mqtts://x:8883",
            "mqtt://",
            "mqtt://:1883",
            "mqtt://x:0",
            "mqtt://x:99999",
            "mqtt://x:port",
            "mqtt://user:secret@x",
            "mqtt://x/topic",
            "x:1883",
            "mqtt://[::1",
        ] {
            let e = parse_url(bad).unwrap_err();
            assert!(e.starts_with("an mqtt://HOST[:PORT] URL"), "{bad}: {e}");
        }
        assert!(
            parse_url("mqtts://x")
                .unwrap_err()
                .contains("not supported")
        );
        assert!(
            parse_url("mqtt://u:p@x")
                .unwrap_err()
                .contains("output.mqtt.username")
        );
    }

    #[test]
    fn hub_names_are_one_topic_level() {
        assert_eq!(sanitise_topic_level("studio-a.local"), "studio-a.local");
        assert_eq!(sanitise_topic_level("a/b+c#d e"), "a-b-c-d-e");
        assert_eq!(sanitise_topic_level(""), "hub");
        assert!(valid_topic_level(&default_hub()), "{}", default_hub());
        assert!(valid_topic_level("hub_1"));
        for bad in ["", "a/b", "a+", "#", "a b", "x\u{0}", &"h".repeat(65)] {
            assert!(!valid_topic_level(bad), "{bad:?}");
        }
        assert_eq!(joints_topic("h", 3), "mocapd/h/3/joints");
        assert_eq!(status_topic("h"), "mocapd/h/status");
    }

    #[test]
    fn with_no_broker_frames_fail_at_once_and_stopping_is_prompt() {
        // A port nothing listens on: every attempt is refused.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let config = MqttConfig {
            url: Some(format!("mqtt://127.0.0.1:{port}")),
            hub: Some("test".into()),
            ..MqttConfig::default()
        };
        let mut sink = MqttSink::start(&config).unwrap().unwrap();
        assert_eq!(sink.hub(), "test");
        let frame = OutputFrame {
            joints: mocap_pipeline::JointFrame {
                frame: 1,
                time_ns: 1,
                garment: 1,
                estimator: "baseline".into(),
                calibrated: false,
                joints: Vec::new(),
            },
            skeleton: Arc::new(mocap_kinematics::Skeleton::default_13()),
            calibration: None,
            segments: None,
            emitted_ns: 1,
        };
        let started = std::time::Instant::now();
        for _ in 0..100 {
            assert!(sink.send(&frame).is_err());
        }
        assert!(started.elapsed() < Duration::from_millis(100));
        let started = std::time::Instant::now();
        sink.finish().unwrap();
        assert!(
            started.elapsed() < Duration::from_secs(1),
            "{:?}",
            started.elapsed()
        );
    }
}
