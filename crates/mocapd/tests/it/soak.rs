//! `mocapd soak` against the real `mocapd run`: its accounting agrees with the sender's
//! (every datagram sent is received by the service or counted as dropped), the frames it
//! counts are the service's 30 fps per garment, and the service stops cleanly. The figures
//! themselves (processing p99, memory growth) are measurements, reported, never asserted.

use crate::api_support::{real_time, temp_dir};
use crate::cli_support::{mocapd, mocapd_ok};

#[test]
fn a_short_soak_accounts_for_every_datagram_and_frame() {
    let _real_time = real_time();
    let dir = temp_dir("soak");
    let json = dir.join("soak.json");
    let markdown = mocapd_ok(&[
        "soak",
        "--garments",
        "2",
        "--seconds",
        "5",
        "--sample-every",
        "1",
        "--json",
        json.to_str().unwrap(),
    ]);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["service_exit"], 0, "{markdown}");
    assert_eq!(report["imus_per_garment"], 26);
    let samples = report["samples"].as_array().unwrap();
    assert!(samples.len() >= 8, "{markdown}");
    let last = samples.last().unwrap();
    let sent = report["datagrams_sent"].as_u64().unwrap();
    let (received, service_dropped, kernel_dropped) = (
        last["datagrams_received"].as_u64().unwrap(),
        last["service_dropped"].as_u64().unwrap(),
        last["kernel_dropped"].as_u64().unwrap(),
    );
    // 2 garments x 26 IMUs at 200 Hz for ~8 s: thousands of datagrams.
    assert!(sent > 5_000, "{markdown}");
    assert_eq!(
        received + kernel_dropped,
        sent,
        "what the service read plus what the kernel dropped is what was sent: {markdown}"
    );
    assert!(service_dropped <= received);
    // Frames: 30 fps per garment over the steady window, to within a frame per garment at
    // each end of the window (the scrapes are not on the frame grid).
    let steady_s = report["steady_s"].as_f64().unwrap();
    let frames = report["steady_frames"].as_f64().unwrap();
    assert!(steady_s >= 2.0, "{markdown}");
    assert!(
        (frames - 60.0 * steady_s).abs() <= 4.0 + 0.05 * 60.0 * steady_s,
        "{frames} frames in {steady_s} s: {markdown}"
    );
    assert!(last["rss_kib"].as_u64().unwrap() > 1024);
    assert!(markdown.contains("| t (s) | RSS (MiB) |"), "{markdown}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_soak_with_bad_settings_is_one_line_and_a_failure() {
    let output = mocapd(&["soak", "--skeleton", "no_such_skeleton", "--seconds", "1"]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("no_such_skeleton"), "{stderr}");
}
