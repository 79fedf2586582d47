//! The live 3D view in a real browser: `mocapd demo --http ADDR` prints the page's URL;
//! headless Chromium (driven over the DevTools protocol by tests/python/live_view.py) loads
//! it, draws the calibrated skeleton from the frame stream at about 30 fps with every joint
//! listed, two screenshots some frames apart differ in the skeleton region, and the page
//! logs no console error, exception or failed load. The stream itself (`GET /live`) is read
//! here too: Server-Sent Events of one JSON frame each, every segment placed.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use crate::api_support::{get, temp_dir};
use crate::bvh_support::python_with;
use crate::cli_support::{Running, free_tcp_port};
use serde_json::Value;

/// The Chromium executable: `MOCAPD_CHROMIUM`, or `chromium` / `chromium-browser` on PATH.
/// Under CI=true its absence fails the test (the test command installs it as root).
fn chromium() -> Option<PathBuf> {
    let candidates = std::env::var_os("MOCAPD_CHROMIUM")
        .map(PathBuf::from)
        .into_iter()
        .chain(["chromium", "chromium-browser"].map(PathBuf::from));
    for candidate in candidates {
        let works = Command::new(&candidate)
            .arg("--version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if works {
            return Some(candidate);
        }
    }
    let message = "no Chromium (apt-get install chromium, or set MOCAPD_CHROMIUM)";
    assert!(!mocap_testdata::in_ci(), "{message}; CI=true requires it");
    eprintln!("SKIPPED: {message}");
    None
}

/// The first `count` Server-Sent Events of `GET /live`, as JSON.
fn live_events(addr: std::net::SocketAddr, count: usize) -> (String, Vec<Value>) {
    let mut socket = TcpStream::connect(addr).unwrap();
    socket
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    write!(
        socket,
        "GET /live HTTP/1.1\r\nHost: localhost\r\nAccept: text/event-stream\r\n\r\n"
    )
    .unwrap();
    let mut reader = BufReader::new(socket);
    let mut head = String::new();
    loop {
        let mut line = String::new();
        reader.read_line(&mut line).unwrap();
        if line.trim().is_empty() {
            break;
        }
        head.push_str(&line);
    }
    let mut events = Vec::new();
    let mut line = String::new();
    while events.len() < count {
        line.clear();
        assert!(reader.read_line(&mut line).unwrap() > 0, "the stream ended");
        // Chunked framing: size lines and blank lines carry no `data:`.
        if let Some(data) = line.trim_end().strip_prefix("data: ") {
            events.push(serde_json::from_str(data).unwrap());
        }
    }
    (head, events)
}

#[test]
fn chromium_draws_the_demo_live_without_console_errors() {
    let Some(chromium) = chromium() else { return };
    let Some(python) = python_with("websockets, PIL") else {
        return;
    };
    let dir = temp_dir("live-view");
    let port = free_tcp_port();
    let address = format!("127.0.0.1:{port}");
    let mut demo = Running(Some(
        Command::new(env!("CARGO_BIN_EXE_mocapd"))
            .args([
                "demo",
                "--seconds",
                "25",
                "--no-table",
                "--motion",
                "boxing",
            ])
            .args(["--http", &address, "--out"])
            .arg(dir.join("demo.mcap"))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    ));
    let mut stdout = BufReader::new(demo.child().stdout.take().unwrap());
    let url = loop {
        let mut line = String::new();
        assert!(stdout.read_line(&mut line).unwrap() > 0, "demo ended early");
        if let Some(rest) = line.strip_prefix("live 3D view: ") {
            break rest.split_whitespace().next().unwrap().to_owned();
        }
    };
    assert_eq!(url, format!("http://{address}/"));

    // The page and the vendored library come from the binary.
    let page = get(address.parse().unwrap(), "/");
    assert_eq!(page.code, 200);
    assert!(page.head.contains("text/html"), "{}", page.head);
    assert!(page.body.contains("/ui/app.js"));
    let three = get(address.parse().unwrap(), "/ui/three.core.js");
    assert_eq!(three.code, 200);
    assert!(three.body.contains("const REVISION = '187'"));

    let output = Command::new(&python)
        .arg(mocap_testdata::workspace_root().join("tests/python/live_view.py"))
        .arg(&chromium)
        .arg(&url)
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "live_view.py: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(report["problems"], serde_json::json!([]), "{report}");
    assert_eq!(report["webgl"], true, "{report}");
    assert_eq!(report["state"], "calibrated", "{report}");
    assert_eq!(report["joints"], 12, "{report}");
    let fps: f64 = report["fps"]
        .as_str()
        .unwrap()
        .trim_end_matches(" fps")
        .parse()
        .unwrap();
    assert!((25.0..=35.0).contains(&fps), "{report}");
    let frames = report["frame_2"].as_u64().unwrap() - report["frame_1"].as_u64().unwrap();
    assert!((10..=60).contains(&frames), "{report}");
    // The skeleton is drawn (light bones and joints on the dark ground) and it moved.
    assert!(report["bright_pixels"].as_u64() > Some(1000), "{report}");
    assert!(report["changed_pixels"].as_u64() > Some(500), "{report}");

    // The stream the page reads: one frame per event, every segment placed.
    let (head, events) = live_events(address.parse().unwrap(), 5);
    assert!(head.contains("text/event-stream"), "{head}");
    for pair in events.windows(2) {
        assert!(pair[1]["frame"].as_u64() > pair[0]["frame"].as_u64());
    }
    let segments = events[4]["segments"]
        .as_array()
        .expect("a calibrated frame");
    assert_eq!(segments.len(), 13);
    assert_eq!(segments[0]["parent"], Value::Null);
    assert_eq!(events[4]["joints"].as_array().unwrap().len(), 12);

    let mut child = demo.take();
    child.kill().unwrap();
    child.wait().unwrap();
    let mut rest = String::new();
    let _ = stdout.read_to_string(&mut rest);
    let _ = std::fs::remove_dir_all(&dir);
}
