//! `mocapd gate-floor` on the validation trials of a planner benchmark: it reads only
//! validation trials, its baseline and floor-0 figures are what `mocapd eval` gives on the
//! same files, it chooses each joint's floor by the rule (never worse on any benchmark,
//! then the lowest relative squared error), and the model it writes carries the floors and
//! scores as the sweep says, at or below the baseline.

use std::path::Path;

use serde_json::Value;

use crate::cli_support::{mocapd, mocapd_ok};
use crate::recording_support::scratch_dir;
use crate::simulate_benchmark::run_and_interrupt_with;

const SHIPPED: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../models/e2e_default_13.onnx"
);

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// `mocapd eval FILES --estimator KIND [--model M]`: overall (RMSE, MAE).
fn eval(files: &[String], kind: &str, model: Option<&Path>, json: &Path) -> (f64, f64) {
    let mut args: Vec<&str> = vec!["eval"];
    args.extend(files.iter().map(String::as_str));
    args.extend(["--estimator", kind, "--json", json.to_str().unwrap()]);
    if let Some(model) = model {
        args.extend(["--model", model.to_str().unwrap()]);
    }
    mocapd_ok(&args);
    let overall = &read_json(json)["overall"];
    (
        overall["rmse_deg"].as_f64().unwrap(),
        overall["mae_deg"].as_f64().unwrap(),
    )
}

fn score(value: &Value) -> (f64, f64) {
    (
        value["rmse_deg"].as_f64().unwrap(),
        value["mae_deg"].as_f64().unwrap(),
    )
}

fn close(a: (f64, f64), b: (f64, f64)) -> bool {
    (a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9
}

#[test]
fn the_gate_floor_is_chosen_by_the_rule_on_validation_trials_and_written_into_the_model() {
    let bench = scratch_dir("gate-floor-bench");
    // At least two validation trials, then a test trial beside them that must be ignored.
    run_and_interrupt_with(&bench, 1, &["--categories", "validation"]);
    let manifest = read_json(&bench.join("manifest.json"));
    let files: Vec<String> = manifest["trials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            bench
                .join(t["file"].as_str().unwrap())
                .display()
                .to_string()
        })
        .collect();
    // A fresh manifest (the helper waits for it to list a trial); the files stay.
    std::fs::remove_file(bench.join("manifest.json")).unwrap();
    run_and_interrupt_with(&bench, 0, &["--categories", "test_subjects"]);
    let work = scratch_dir("gate-floor-out");
    // The shipped model carries floors already: this copy has none (every floor 0).
    let unfloored = work.join("unfloored.onnx");
    let bytes = std::fs::read(SHIPPED).unwrap();
    let bytes =
        mocap_infer::with_metadata(&bytes, &[(mocap_infer::keys::GATE_FLOOR, "0")]).unwrap();
    std::fs::write(&unfloored, bytes).unwrap();
    let out = work.join("floored.onnx");
    let sweep = work.join("sweep.json");
    let output = mocapd(&[
        "gate-floor",
        "--model",
        SHIPPED,
        "--benchmark",
        bench.to_str().unwrap(),
        "--floors",
        "0.5,0,0.9",
        // The mean rule, recomputed below from the sums; the bootstrap is unit-tested.
        "--confidence",
        "0",
        "--out",
        out.to_str().unwrap(),
        "--json",
        sweep.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    let sweep = read_json(&sweep);

    // One set per motion source, together exactly the validation trials.
    let sets = sweep["sets"].as_array().unwrap();
    let set_files = |set: &Value| -> Vec<String> {
        set["files"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| bench.join(f.as_str().unwrap()).display().to_string())
            .collect()
    };
    let mut listed: Vec<String> = sets.iter().flat_map(set_files).collect();
    listed.sort();
    let mut expected_files = files.clone();
    expected_files.sort();
    assert_eq!(listed, expected_files);
    assert!(sets.iter().all(|s| s["preset"] == "tight"));

    // The same figures as `mocapd eval` on the same files.
    let json = work.join("eval.json");
    let rows = sweep["rows"].as_array().unwrap();
    let floors: Vec<f64> = rows.iter().map(|r| r["floor"].as_f64().unwrap()).collect();
    assert_eq!(
        floors,
        [0.0, 0.5, 0.9, 1.0],
        "ascending, with 1 (the baseline) added"
    );
    for (k, set) in sets.iter().enumerate() {
        let baseline = eval(&set_files(set), "baseline", None, &json);
        assert!(close(score(&set["baseline"]), baseline), "{set}");
        let as_trained = eval(&set_files(set), "e2e", Some(&unfloored), &json);
        assert!(close(score(&rows[0]["scores"][k]), as_trained));
        // A floor of 1 is the baseline exactly.
        assert!(close(score(&rows[3]["scores"][k]), baseline));
    }

    // The rule, recomputed per joint from the sums (one garment: its pooled baseline).
    let sums = |s: &Value, joint: usize| {
        let j = &s["joints"][joint];
        (
            j["squared"].as_f64().unwrap(),
            j["absolute"].as_f64().unwrap(),
        )
    };
    let base_total: f64 = sets
        .iter()
        .map(|set| (0..12).map(|j| sums(&set["baseline"], j).0).sum::<f64>())
        .sum();
    let expected: Vec<f64> = (0..12)
        .map(|joint| {
            rows.iter()
                .filter(|r| {
                    sets.iter().enumerate().all(|(k, set)| {
                        let (m, b) = (sums(&r["scores"][k], joint), sums(&set["baseline"], joint));
                        m.0 <= b.0 && m.1 <= b.1
                    })
                })
                .map(|r| {
                    let cost: f64 = (0..sets.len())
                        .map(|k| sums(&r["scores"][k], joint).0 / base_total)
                        .sum();
                    (cost, r["floor"].as_f64().unwrap())
                })
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)))
                .map_or(1.0, |(_, floor)| floor)
        })
        .collect();
    let chosen: Vec<f64> = sweep["floors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_f64().unwrap())
        .collect();
    assert_eq!(chosen, expected, "{sweep}");
    assert!(stdout.contains("| **per joint (chosen)** |"), "{stdout}");

    // The written model scores as the sweep says, at or below the baseline in every set.
    assert!(output.status.success(), "{stderr}");
    assert_eq!(sweep["safe"], true);
    for (k, set) in sets.iter().enumerate() {
        let written = eval(&set_files(set), "e2e", Some(&out), &json);
        assert!(close(written, score(&sweep["chosen"][k])));
        let baseline = score(&set["baseline"]);
        assert!(written.0 <= baseline.0 && written.1 <= baseline.1);
    }

    // A model without a gate: per joint, its answer (0) or the baseline's (1).
    let hybrid = work.join("hybrid_unfloored.onnx");
    let bytes = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/hybrid_default_13.onnx"
    ))
    .unwrap();
    let bytes =
        mocap_infer::with_metadata(&bytes, &[(mocap_infer::keys::GATE_FLOOR, "0")]).unwrap();
    std::fs::write(&hybrid, bytes).unwrap();
    let hybrid_out = work.join("hybrid.onnx");
    let sweep_path = work.join("hybrid.json");
    mocapd_ok(&[
        "gate-floor",
        "--model",
        hybrid.to_str().unwrap(),
        "--benchmark",
        bench.to_str().unwrap(),
        "--out",
        hybrid_out.to_str().unwrap(),
        "--json",
        sweep_path.to_str().unwrap(),
    ]);
    let sweep = read_json(&sweep_path);
    let rows: Vec<f64> = sweep["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["floor"].as_f64().unwrap())
        .collect();
    assert_eq!(rows, [0.0, 1.0]);
    assert!(
        sweep["floors"]
            .as_array()
            .unwrap()
            .iter()
            .all(|f| f == 0.0 || f == 1.0)
    );
    let sets = sweep["sets"].as_array().unwrap();
    for (k, set) in sets.iter().enumerate() {
        let as_trained = eval(&set_files(set), "hybrid", Some(&hybrid), &json);
        assert!(close(score(&sweep["rows"][0]["scores"][k]), as_trained));
        // Every joint at floor 1: the hybrid answers exactly as the baseline does.
        assert!(close(
            score(&sweep["rows"][1]["scores"][k]),
            score(&set["baseline"])
        ));
        let written = eval(&set_files(set), "hybrid", Some(&hybrid_out), &json);
        assert!(close(written, score(&sweep["chosen"][k])));
        let baseline = score(&set["baseline"]);
        assert!(written.0 <= baseline.0 && written.1 <= baseline.1);
    }
}

#[test]
fn gate_floor_refuses_what_it_cannot_use_in_one_line() {
    let work = scratch_dir("gate-floor-refusals");
    let missing = work.join("missing.onnx");
    for (args, expected) in [
        (
            vec!["--model", missing.to_str().unwrap(), "--benchmark", "."],
            "missing.onnx",
        ),
        (
            vec!["--model", SHIPPED, "--benchmark", ".", "--floors", "1.5"],
            "not in [0, 1]",
        ),
        (
            vec!["--model", SHIPPED, "--benchmark", work.to_str().unwrap()],
            "holds no .mcap recordings",
        ),
    ] {
        let output = mocapd(&[&["gate-floor"][..], &args].concat());
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{args:?}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
    // A confidence outside [0, 1) is refused by the flag parser, in one line too.
    for bad in ["1", "1.5", "sure"] {
        let output = mocapd(&[
            "gate-floor",
            "--model",
            SHIPPED,
            "--benchmark",
            ".",
            "--confidence",
            bad,
        ]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(2), "{bad}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains("expected auto or a number in [0, 1)"),
            "{stderr}"
        );
    }
}
