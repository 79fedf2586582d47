//! `mocapd run --record` killed with SIGKILL mid-recording: the file is still readable, and
//! it holds every datagram received up to at most about a second before the kill (chunks
//! are closed at least every second). Also: SIGTERM stops the service cleanly with exit 0
//! and a finished recording; a bad flag or config is one line and a non-zero exit.

use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use mocap_kinematics::Skeleton;
use mocap_lab::simulate::udp::{live_epoch_ns, stream};
use mocap_recording::{RecordingReader, topic};
use mocap_sim::{Looseness, MotionKind, Simulation, Subject, TrialSpec};

fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn start(record: &std::path::Path, port: u16) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_mocapd"))
        .args(["run", "--no-http", "--quiet", "--bind"])
        .arg(format!("127.0.0.1:{port}"))
        .arg("--record")
        .arg(record)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("mocapd starts")
}

/// Stream a simulated trial to the port in real time on another thread.
fn stream_trial(port: u16, seconds: f64) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        let mut spec = TrialSpec::new("kill", Subject::generate(1, 0), 4, Looseness::Loose);
        spec.epoch_ns = live_epoch_ns();
        let motion = MotionKind::Walking.build(&spec.subject.clone(), seconds, 13, 4);
        let sim = Simulation::new(spec, &Skeleton::default_13(), motion).unwrap();
        let target = format!("127.0.0.1:{port}").parse().unwrap();
        stream(sim, target, 1.0, None, &AtomicBool::new(false), || {})
            .map(|c| c.trial.datagrams)
            .unwrap_or(0)
    })
}

#[test]
fn a_killed_recording_loses_at_most_about_a_second() {
    let _real_time = crate::api_support::real_time();
    let record = std::env::temp_dir().join(format!("mocapd-kill-{}.mcap", std::process::id()));
    let port = free_port();
    let mut child = start(&record, port);
    std::thread::sleep(Duration::from_millis(300));
    let streamer = stream_trial(port, 20.0);
    // Let it record for ~4 s of data (the stream starts on the next whole second), then
    // kill it without warning.
    std::thread::sleep(Duration::from_millis(5000));
    child.kill().expect("SIGKILL");
    let killed_at_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    child.wait().unwrap();
    let reader = RecordingReader::open(&record).expect("a killed recording still opens");
    assert!(
        reader.truncation().is_some(),
        "a killed recording has no summary"
    );
    let datagrams = reader.message_count(topic::GARMENT_DATAGRAM.name);
    // Every message up to the last readable one is intact and in order.
    let times: Vec<u64> = reader
        .messages(Some(&[topic::GARMENT_DATAGRAM.name]))
        .unwrap()
        .map(|m| m.expect("readable").publish_time_ns)
        .collect();
    assert_eq!(times.len() as u64, datagrams);
    assert!(times.windows(2).all(|w| w[0] <= w[1]));
    let (first, last) = (times[0], *times.last().unwrap());
    // At most about a second lost: the writer closes and syncs its chunk every second.
    let lost_s = killed_at_ns.saturating_sub(last) as f64 * 1e-9;
    assert!(
        lost_s <= 1.3,
        "the last {lost_s:.2} s before the kill were lost ({datagrams} datagrams kept)"
    );
    // And nothing before that: the garment sends 5 nodes × 50 datagrams/s.
    let kept_s = (last - first) as f64 * 1e-9;
    assert!(kept_s >= 2.5, "only {kept_s:.2} s kept");
    assert!(
        datagrams as f64 >= 0.95 * 250.0 * kept_s,
        "{datagrams} datagrams in {kept_s:.2} s"
    );
    drop(streamer);
    let _ = std::fs::remove_file(&record);
}

#[test]
fn sigterm_stops_cleanly_with_a_finished_recording() {
    let _real_time = crate::api_support::real_time();
    let record = std::env::temp_dir().join(format!("mocapd-term-{}.mcap", std::process::id()));
    let port = free_port();
    let mut child = start(&record, port);
    std::thread::sleep(Duration::from_millis(300));
    let streamer = stream_trial(port, 2.0);
    let sent = streamer.join().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let status = Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status()
        .unwrap();
    assert!(status.success());
    let exit = child.wait().unwrap();
    assert!(exit.success(), "SIGTERM exits 0: {exit:?}");
    let reader = RecordingReader::open(&record).unwrap();
    assert!(reader.truncation().is_none(), "the recording was finished");
    assert_eq!(
        reader.message_count(topic::GARMENT_DATAGRAM.name),
        sent,
        "every datagram recorded"
    );
    assert!(reader.message_count(topic::POSE_JOINTS.name) > 100);
    let _ = std::fs::remove_file(&record);
}

#[test]
fn bad_flags_and_configs_are_one_line_and_a_non_zero_exit() {
    let dir = std::env::temp_dir();
    let bad = dir.join(format!("mocapd-bad-{}.toml", std::process::id()));
    std::fs::write(&bad, "[pipeline]\njitter_delay_ms = \"soon\"\n").unwrap();
    for args in [
        vec!["run".to_string(), "--bogus".to_string()],
        vec![
            "run".into(),
            "--config".into(),
            "/nonexistent/mocapd.toml".into(),
        ],
        vec!["run".into(), "--config".into(), bad.display().to_string()],
        vec!["run".into(), "--estimator".into(), "magic".into()],
        vec!["replay".into(), "/nonexistent.mcap".into()],
        vec!["demo".into(), "--seconds".into(), "-3".into()],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_mocapd"))
            .args(&args)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{args:?} must fail");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            stderr.trim_end().lines().count(),
            1,
            "{args:?}: one line, got {stderr:?}"
        );
        assert!(stderr.starts_with("mocapd: error: "), "{args:?}: {stderr}");
    }
    let _ = std::fs::remove_file(&bad);
}
