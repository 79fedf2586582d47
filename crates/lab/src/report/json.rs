//! `figures.json` (with `--dump`): every number of the report at full precision, keyed so
//! that an independent program can recompute each from the dumped frames
//! (`tests/python/report_check.py` does).
//!
//! Runs are named by benchmark slug (`loose-1imu`, the dump's `benchmark` column),
//! estimator and model file (`none` for the baseline), as in the dump.

use serde_json::{Value, json};

use super::rows::{BenchResults, Cell, ReportData, Row};
use super::text::SPLITS;

fn run_id(results: &BenchResults, run: usize) -> Value {
    let r = &results.runs[run];
    json!({
        "benchmark": results.bench.slug(),
        "estimator": r.kind.as_str(),
        "model": r.model_name(),
    })
}

fn cell_json(data: &ReportData, row: &Row, kind: &str, cell: &Cell) -> Value {
    let (b, run) = match (&row.bench, cell) {
        (Err(reason), _) | (_, Cell::NotRun(reason)) => {
            return json!({ "estimator": kind, "not_run": reason });
        }
        (Ok(b), Cell::Run(run)) => (*b, *run),
    };
    let results = &data.benches[b];
    let mut entry = run_id(results, run);
    for (split, name) in SPLITS {
        let overall = results
            .pooled(run, split)
            .evaluation
            .report()
            .errors
            .overall;
        entry[name] = json!({
            "rmse_deg": overall.euler_rmse_deg,
            "mae_deg": overall.euler_mae_deg,
            "joint_frames": overall.valid,
        });
    }
    entry
}

/// Every scored category of every row, and every held-out CMU performer and clip of the
/// clip table's rows, each pooled over its trials: the figures of the report's "By
/// category of held-out data" and "Held-out CMU performers, clip by clip".
fn groups_json(data: &ReportData) -> Vec<Value> {
    let clip_rows: std::collections::BTreeSet<usize> = data
        .clip_table_rows()
        .into_iter()
        .map(|(i, ..)| i)
        .collect();
    let mut out = Vec::new();
    for (i, row) in data.rows.iter().enumerate() {
        let Ok(b) = row.bench else { continue };
        let results = &data.benches[b];
        let bench = &results.bench;
        let mut groups: Vec<(String, Vec<usize>)> = bench
            .scored_categories()
            .into_iter()
            .map(|c| (c.name().to_owned(), bench.category_indices(c)))
            .collect();
        if clip_rows.contains(&i) {
            for performer in bench.cmu_performers() {
                groups.extend(
                    performer
                        .groups()
                        .into_iter()
                        .map(|(name, trials)| (format!("cmu {name}"), trials)),
                );
            }
        }
        for (group, indices) in groups {
            let runs: Vec<Value> = row
                .cells
                .iter()
                .filter_map(|(_, cell)| match cell {
                    Cell::Run(run) => {
                        let mut entry = run_id(results, *run);
                        entry["rmse_deg"] = json!(results.rmse_over(*run, &indices));
                        Some(entry)
                    }
                    Cell::NotRun(_) => None,
                })
                .collect();
            let trials: Vec<&str> = indices
                .iter()
                .map(|&i| bench.trials[i].trial_id.as_str())
                .collect();
            out.push(json!({ "row": row.label(), "group": group, "trials": trials, "runs": runs }));
        }
    }
    out
}

/// The figures as JSON.
pub fn figures_json(data: &ReportData) -> Value {
    let row = &data.rows[0];
    let main = &data.benches[0];
    let rows: Vec<Value> = data
        .rows
        .iter()
        .map(|r| {
            json!({
                "label": r.label(),
                "looseness": r.looseness,
                "imus_per_segment": r.imus,
                "ir": r.ir,
                "cells": r.cells.iter().map(|(k, c)| cell_json(data, r, k.as_str(), c)).collect::<Vec<_>>(),
            })
        })
        .collect();
    let mut fig7 = json!({});
    let mut fig9 = json!({});
    for ((split, name), bins) in SPLITS.iter().zip(&data.speed_bins) {
        let mut per_estimator = json!({});
        for (kind, cell) in &row.cells {
            if let (Cell::Run(run), Ok(0)) = (cell, &row.bench) {
                let moments = main.pooled(*run, *split).moments;
                let joints: Vec<Value> = main
                    .bench
                    .skeleton
                    .joint_names()
                    .iter()
                    .zip(moments.joints())
                    .map(|(joint, m)| {
                        json!({ "joint": joint, "mean_deg": m.mean(), "std_deg": m.std(), "samples": m.count() })
                    })
                    .collect();
                per_estimator[kind.as_str()] =
                    json!({ "run": run_id(main, *run), "joints": joints });
            }
        }
        fig7[*name] = per_estimator;
        fig9[*name] = bins
            .iter()
            .map(|bin| {
                let mut rmse = json!({});
                for ((kind, _), value) in row.cells.iter().zip(&bin.rmse_deg) {
                    rmse[kind.as_str()] = json!(value);
                }
                json!({
                    "trials": bin.trials.iter().map(|&i| main.bench.trials[i].trial_id.clone()).collect::<Vec<_>>(),
                    "mean_speed_hz": bin.mean_hz,
                    "rmse_deg": rmse,
                })
            })
            .collect();
    }
    let speeds: Vec<Value> = data
        .benches
        .iter()
        .flat_map(|results| {
            results.bench.trials.iter().zip(&results.trials).map(|(trial, scores)| {
                json!({
                    "benchmark": results.bench.slug(),
                    "trial_id": trial.trial_id,
                    "split": if trial.split == mocap_infer::Split::Unseen { "unseen" } else { "seen" },
                    "frames": scores.frames,
                    "mean_hz": scores.speed.map(|s| s.mean_hz),
                    "dominant_hz": scores.speed.map(|s| s.dominant_hz),
                })
            })
        })
        .collect();
    let profile = data.profile.as_ref().map(|p| {
        json!({
            "trial_id": main.bench.trials[p.trial].trial_id,
            "joint": main.bench.skeleton.joint_names()[p.joint],
            "why": p.why,
        })
    });
    json!({
        "command": data.command,
        "split_seed": data.split_seed,
        "table1": rows[0]["cells"],
        "rows": rows,
        "fig7": fig7,
        "fig8": profile,
        "fig9": fig9,
        "trials": speeds,
        "groups": groups_json(data),
    })
}
