//! Differential test against the independent Python reference decoder (python/decode.py,
//! written from docs/protocol.md with `struct` and `zlib.crc32` only): on the document's
//! vectors and on a few hundred generated valid, resealed-corrupt and garbage datagrams, both
//! decoders must agree on every field, every reason and every error detail.
//! Skipped, with a notice, where python3 is not installed.

mod common;

use std::io::Write;
use std::process::{Command, Stdio};

use common::{batch_within, decode_json, doc_vectors, reseal, same_json, to_hex, vector_limits};
use mocap_protocol::{HEADER_LEN, SAMPLE_LEN, SlotLimits, encode_to_vec};
use proptest::strategy::{Strategy, ValueTree};
use proptest::test_runner::TestRunner;
use serde_json::Value;

/// Runs the reference decoder on `datagrams`, one JSON value per datagram; `None` without
/// python3.
fn python_decode(datagrams: &[Vec<u8>], limits: &SlotLimits) -> Option<Vec<Value>> {
    let spawned = Command::new("python3")
        .arg(common::python_decoder())
        .args(["--segments", &limits.segments().to_string()])
        .args(["--imus", &limits.imus_per_segment().to_string()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn();
    let mut child = match spawned {
        Ok(child) => child,
        Err(error) => {
            eprintln!("SKIPPED: python3 is not available ({error})");
            return None;
        }
    };
    let input: String = datagrams.iter().map(|d| to_hex(d) + "\n").collect();
    // Write from another thread so a full stdout pipe cannot deadlock the two processes.
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || stdin.write_all(input.as_bytes()));
    let output = child.wait_with_output().unwrap();
    writer.join().unwrap().unwrap();
    let text = String::from_utf8(output.stdout).unwrap();
    let values: Vec<Value> = text
        .lines()
        .map(|line| serde_json::from_str(line).unwrap())
        .collect();
    assert_eq!(
        values.len(),
        datagrams.len(),
        "one output line per datagram"
    );
    Some(values)
}

fn assert_agree(datagrams: &[Vec<u8>], limits: &SlotLimits) {
    let Some(python) = python_decode(datagrams, limits) else {
        return;
    };
    for (bytes, from_python) in datagrams.iter().zip(&python) {
        let from_rust = decode_json(bytes, limits);
        assert!(
            same_json(&from_rust, from_python),
            "decoders disagree on {}:\n  rust   {from_rust}\n  python {from_python}",
            to_hex(bytes)
        );
    }
}

#[test]
fn the_reference_decoder_agrees_on_the_documented_vectors() {
    let vectors = doc_vectors();
    let datagrams: Vec<Vec<u8>> = vectors.iter().map(|v| v.bytes.clone()).collect();
    if let Some(python) = python_decode(&datagrams, &vector_limits()) {
        for (vector, from_python) in vectors.iter().zip(&python) {
            assert!(
                same_json(&vector.expected, from_python),
                "vector {}: python gives {from_python}",
                vector.name
            );
        }
    }
}

#[test]
fn the_reference_decoder_agrees_on_generated_datagrams() {
    let limits = SlotLimits::new(13, 2).unwrap();
    let mut runner = TestRunner::deterministic();
    let mut datagrams = Vec::new();
    for round in 0..400usize {
        let (header, samples) = batch_within(limits)
            .new_tree(&mut runner)
            .unwrap()
            .current();
        let mut bytes = encode_to_vec(&header, &samples).unwrap();
        // A quarter valid; the rest altered, most of them resealed so that the checks behind
        // the CRC are reached.
        let sample = HEADER_LEN + SAMPLE_LEN * (round % samples.len().max(1));
        let has_sample = !samples.is_empty();
        match round % 8 {
            0 | 4 => {}
            1 | 2 => {
                let at = (round * 7919) % bytes.len();
                bytes[at] = bytes[at].wrapping_add(1 + (round % 251) as u8);
                if round % 8 == 2 {
                    reseal(&mut bytes);
                }
            }
            3 if has_sample => {
                // NaN in each float field in turn; in the IR field, half the time with the
                // IR flag cleared, where it must be ignored.
                let field = (round / 8) % 11;
                let at = sample + 4 + 4 * field;
                bytes[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
                if field == 10 && (round / 88) % 2 == 0 {
                    bytes[sample + 3] = 0;
                }
                reseal(&mut bytes);
            }
            5 if has_sample => {
                // A slot just outside the skeleton, or one far outside it.
                match round % 3 {
                    0 => bytes[sample] = 13,
                    1 => bytes[sample + 1] = 2,
                    _ => bytes[sample] = 255,
                }
                reseal(&mut bytes);
            }
            6 => {
                // Each header-level defect in turn, then several at once (the reported one
                // shows the check order), resealed.
                let mut defects = match (round / 8) % 7 {
                    5 => vec![2, 3],
                    6 => vec![5, 4, 6],
                    kind => vec![kind],
                };
                defects.retain(|&d| d < 4 || has_sample);
                for defect in defects {
                    match defect {
                        0 => bytes[(round / 56) % 4] ^= 0x20,          // magic
                        1 => bytes[4] = 2 + (round % 200) as u8,       // version
                        2 => bytes[26 + (round / 56) % 2] = 0x01,      // header reserved
                        3 => bytes[20..24].fill(0),                    // period
                        4 => bytes[sample + 3] |= 0x80,                // sample flags
                        5 => bytes[sample + 4..sample + 8].fill(0xFF), // NaN accelerometer.x
                        _ => bytes[sample] = 200,                      // slot
                    }
                }
                reseal(&mut bytes);
            }
            7 => match (round / 8) % 2 {
                0 => bytes.truncate((round * 13) % bytes.len()),
                _ => bytes.extend_from_slice(&[0; SAMPLE_LEN]),
            },
            _ => {}
        }
        datagrams.push(bytes);
    }
    let reasons: std::collections::BTreeSet<String> = datagrams
        .iter()
        .filter_map(|d| decode_json(d, &limits)["error"].as_str().map(String::from))
        .collect();
    assert!(
        reasons.len() == mocap_protocol::DecodeError::REASONS.len(),
        "the set misses some reasons: {reasons:?}"
    );
    assert_agree(&datagrams, &limits);
}
