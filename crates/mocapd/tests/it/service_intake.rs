//! Metrics are true from the first datagram: 2000 random datagrams sent to a fresh service
//! (no garment, so no frame is ever built) are all in `/metrics` at once, each malformed
//! reason counted exactly as an independent decode of the same bytes says, and `/status`
//! says what the service waits for.

use crate::api_support::start_baseline;
use crate::api_support::{get, loopback_config, metric, temp_dir};

use std::collections::BTreeMap;
use std::net::UdpSocket;
use std::time::{Duration, Instant};

use mocap_protocol::{SlotLimits, decode_unverified};

/// xorshift64*: reproducible bytes without a dependency.
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
}

/// Random datagrams, some of them starting like the protocol's (magic, a version byte,
/// a plausible length) so that the later checks are reached too.
fn datagrams(count: usize) -> Vec<Vec<u8>> {
    let mut noise = Noise(0x9E37_79B9_7F4A_7C15);
    (0..count)
        .map(|i| {
            let len = match i % 4 {
                0 => (noise.next() % 40) as usize,
                1 => 32 + 48 * (noise.next() % 4) as usize,
                2 => 1473 + (noise.next() % 100) as usize,
                _ => (noise.next() % 600) as usize,
            };
            let mut bytes: Vec<u8> = (0..len).map(|_| noise.next() as u8).collect();
            if i % 2 == 1 && len >= 8 {
                bytes[..4].copy_from_slice(b"MOCP");
                bytes[4] = [1, 2, 3][i % 3];
            }
            bytes
        })
        .collect()
}

#[test]
fn two_thousand_random_datagrams_are_in_the_metrics_at_once() {
    let _real_time = crate::api_support::real_time();
    let dir = temp_dir("intake");
    let (running, target, http) = start_baseline(loopback_config(&dir));
    std::thread::sleep(Duration::from_millis(150));
    let status = get(http, "/status").json();
    assert_eq!(status["state"], "no datagram yet", "{status}");

    let sent = datagrams(2000);
    let mut expected: BTreeMap<&'static str, u64> = BTreeMap::new();
    for bytes in &sent {
        // A hub that knows the authenticated variant accepts version 2 at the version check
        // (docs/protocol.md), as `decode_unverified` does; no random bytes pass the CRC.
        let reason = decode_unverified(bytes, &SlotLimits::UNRESTRICTED)
            .expect_err("random bytes are never a datagram")
            .reason();
        *expected.entry(reason).or_insert(0) += 1;
    }
    assert!(
        expected.len() >= 5,
        "the sample reaches several checks: {expected:?}"
    );
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    for chunk in sent.chunks(100) {
        for bytes in chunk {
            socket.send_to(bytes, target).unwrap();
        }
        // Loopback hands datagrams straight to the receiver's buffer: let it keep up.
        std::thread::sleep(Duration::from_millis(2));
    }
    let started = Instant::now();
    let metrics = loop {
        let text = get(http, "/metrics").body;
        let reasons: f64 = expected
            .keys()
            .filter_map(|r| {
                metric(
                    &text,
                    &format!("mocapd_datagrams_malformed_total{{reason=\"{r}\"}}"),
                )
            })
            .sum();
        if reasons >= 2000.0 || started.elapsed() > Duration::from_secs(3) {
            break text;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(
        started.elapsed() < Duration::from_secs(1),
        "counted within a moment, not with the next frame"
    );
    assert_eq!(
        metric(&metrics, "mocapd_datagrams_received_total"),
        Some(2000.0)
    );
    assert_eq!(metric(&metrics, "mocapd_ingest_dropped_total"), Some(0.0));
    for (reason, count) in &expected {
        assert_eq!(
            metric(
                &metrics,
                &format!("mocapd_datagrams_malformed_total{{reason=\"{reason}\"}}")
            ),
            Some(*count as f64),
            "reason {reason}"
        );
    }
    assert_eq!(
        metric(&metrics, "mocapd_datagrams_foreign_garment_total"),
        Some(0.0)
    );
    // The status says so too, within its refresh.
    std::thread::sleep(Duration::from_millis(250));
    let status = get(http, "/status").json();
    let state = status["state"].as_str().unwrap();
    assert!(
        state.starts_with(
            "no valid datagram of a served garment yet (2000 received: 2000 malformed"
        ),
        "{state}"
    );
    assert_eq!(status["datagrams"]["received"], 2000);
    let summary = running.stop();
    assert_eq!(summary.counters.datagrams, 2000);
    assert_eq!(summary.counters.malformed_total(), 2000);
    assert_eq!(summary.counters.frames, 0);
    let _ = std::fs::remove_dir_all(&dir);
}
