//! Shared by the live-service tests of this binary: one HTTP/1.1 request to the API, a
//! loopback service configuration, metric lookup, and a simulated garment paced in real
//! time, optionally re-encoded as the protocol's authenticated variant.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use mocap_kinematics::Skeleton;
use mocap_lab::simulate::udp::live_epoch_ns;
use mocap_protocol::{Authenticator, SlotLimits, decode, encode_authenticated_to_vec};
use mocap_service::config::Config;
use mocap_sim::{Event, Looseness, MotionKind, Simulation, Subject, TrialSpec};

/// Held by every test of this binary that streams in real time and judges timing: on a
/// 2-core machine several of them at once starve one another's streamers, and the
/// datagrams then arrive late for reasons no code under test has.
pub fn real_time() -> MutexGuard<'static, ()> {
    static REAL_TIME: Mutex<()> = Mutex::new(());
    REAL_TIME
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// An answer: status code, head (status line and headers) and body.
pub struct Answer {
    pub code: u16,
    pub head: String,
    pub body: String,
}

impl Answer {
    /// The body as JSON.
    pub fn json(&self) -> serde_json::Value {
        serde_json::from_str(&self.body).unwrap_or_else(|e| panic!("{e}: {}", self.body))
    }
}

/// One HTTP/1.1 request with extra headers.
pub fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &str,
) -> Answer {
    let mut socket = TcpStream::connect(addr).unwrap();
    socket
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let mut extra = String::new();
    for (name, value) in headers {
        extra.push_str(&format!("{name}: {value}\r\n"));
    }
    if !body.is_empty() {
        extra.push_str("Content-Type: application/json\r\n");
    }
    write!(
        socket,
        "{method} {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n{extra}Content-Length: {}\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let mut response = String::new();
    socket.read_to_string(&mut response).unwrap();
    let code = response.split_whitespace().nth(1).unwrap().parse().unwrap();
    let (head, body) = response.split_once("\r\n\r\n").unwrap_or((&response, ""));
    Answer {
        code,
        head: head.to_owned(),
        body: body.to_owned(),
    }
}

/// `GET path` with no headers.
pub fn get(addr: SocketAddr, path: &str) -> Answer {
    request(addr, "GET", path, &[], "")
}

/// A service config on loopback with free ports, no stdout, recordings in `dir`.
pub fn loopback_config(dir: &std::path::Path) -> Config {
    let mut config = Config::default();
    config.network.bind = "127.0.0.1:0".parse().unwrap();
    config.http.bind = "127.0.0.1:0".parse().unwrap();
    config.output.stdout = false;
    config.recording.dir = dir.to_path_buf();
    config
}

/// The value of the metric line `name` (with its labels, exactly) in an exposition.
pub fn metric(text: &str, name: &str) -> Option<f64> {
    text.lines()
        .find_map(|line| line.strip_prefix(name)?.strip_prefix(' '))
        .map(|value| value.trim().parse().unwrap())
}

/// A fresh temporary folder for one test.
pub fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("mocapd-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A tight-garment trial of `garment_id` (3 s calibration hold, then `seconds` of arm
/// lifts) starting one second from now, in real time.
pub fn trial(garment_id: u16, seed: u64, seconds: f64) -> Simulation {
    let mut spec = TrialSpec::new(
        "live",
        Subject::generate(1 + seed as u32 % 12, 0),
        seed,
        Looseness::Tight,
    );
    spec.garment_id = garment_id;
    spec.epoch_ns = live_epoch_ns() + 1_000_000_000;
    let motion = MotionKind::UpperArmLifts.build(&spec.subject.clone(), seconds, 13, seed);
    Simulation::new(spec, &Skeleton::default_13(), motion).unwrap()
}

/// Send `sim`'s datagrams to `target` at their simulated receive times, each through
/// `each` (which may change it, or add datagrams of its own); returns what was sent.
pub fn pace(
    sim: Simulation,
    target: SocketAddr,
    mut each: impl FnMut(Vec<u8>) -> Vec<Vec<u8>>,
) -> Vec<Vec<u8>> {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let epoch_ns = sim.spec().epoch_ns;
    let wall_now_ns = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    let start = Instant::now() + Duration::from_nanos(epoch_ns.saturating_sub(wall_now_ns));
    let mut sent = Vec::new();
    for event in sim {
        let Event::Datagram(datagram) = event else {
            continue;
        };
        let due = start + Duration::from_nanos(datagram.receive_time_ns.saturating_sub(epoch_ns));
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        for bytes in each(datagram.bytes) {
            socket.send_to(&bytes, target).unwrap();
            sent.push(bytes);
        }
    }
    sent
}

/// The same datagram as the protocol's authenticated variant (version 2) under `key`.
pub fn authenticate(bytes: &[u8], key: &Authenticator) -> Vec<u8> {
    let view =
        decode(bytes, &SlotLimits::UNRESTRICTED).expect("the simulator's datagrams are valid");
    let samples: Vec<_> = view.samples().collect();
    encode_authenticated_to_vec(view.header(), &samples, key).expect("a batch that fits")
}

/// A baseline service on `config` (default_13 skeleton), started: it, its garment socket
/// and its API address.
pub fn start_baseline(config: Config) -> (crate::service_support::Running, SocketAddr, SocketAddr) {
    let skeleton = Skeleton::default_13();
    let service = mocap_service::Service::bind(
        config,
        skeleton.clone(),
        mocap_service::LoadedEstimator::baseline(&skeleton),
    )
    .unwrap();
    let target = service.garment_socket().local_addr;
    let http = service.http_addr().unwrap();
    (
        crate::service_support::Running::start(service),
        target,
        http,
    )
}
