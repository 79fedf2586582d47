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
        "--out",
        out.to_str().unwrap(),
        "--json",
        sweep.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    let sweep = read_json(&sweep);

    let set = &sweep["sets"][0];
    assert_eq!(set["trials"].as_u64().unwrap() as usize, files.len());
    assert_eq!(set["preset"], "tight");

    // The same figures as `mocapd eval` on the same files.
    let json = work.join("eval.json");
    let baseline = eval(&files, "baseline", None, &json);
    assert!(close(score(&set["baseline"]), baseline), "{set}");
    let rows = sweep["rows"].as_array().unwrap();
    let listed: Vec<f64> = rows.iter().map(|r| r["floor"].as_f64().unwrap()).collect();
    assert_eq!(
        listed,
        [0.0, 0.5, 0.9, 1.0],
        "ascending, with 1 (the baseline) added"
    );
    let as_shipped = eval(&files, "e2e", Some(Path::new(SHIPPED)), &json);
    assert!(close(score(&rows[0]["scores"][0]), as_shipped));
    // A floor of 1 is the baseline exactly.
    assert!(close(score(&rows[3]["scores"][0]), baseline));

    // The rule, recomputed per joint from the sums.
    let sums = |s: &Value, joint: usize| {
        let j = &s["joints"][joint];
        (
            j["squared"].as_f64().unwrap(),
            j["absolute"].as_f64().unwrap(),
        )
    };
    let base = &set["baseline"];
    let base_total: f64 = (0..12).map(|j| sums(base, j).0).sum();
    let expected: Vec<f64> = (0..12)
        .map(|joint| {
            let b = sums(base, joint);
            rows.iter()
                .filter(|r| {
                    let m = sums(&r["scores"][0], joint);
                    m.0 <= b.0 && m.1 <= b.1
                })
                .map(|r| {
                    (
                        sums(&r["scores"][0], joint).0 / base_total,
                        r["floor"].as_f64().unwrap(),
                    )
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

    // The written model scores as the sweep says, at or below the baseline.
    assert!(output.status.success(), "{stderr}");
    assert_eq!(sweep["safe"], true);
    let written = eval(&files, "e2e", Some(&out), &json);
    assert!(close(written, score(&sweep["chosen"][0])));
    assert!(written.0 <= baseline.0 && written.1 <= baseline.1);
}

#[test]
fn gate_floor_refuses_what_it_cannot_use_in_one_line() {
    let work = scratch_dir("gate-floor-refusals");
    let ungated = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/hybrid_default_13.onnx"
    );
    for (args, expected) in [
        (
            vec!["--model", ungated, "--benchmark", "."],
            "not a gated residual model",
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
}
