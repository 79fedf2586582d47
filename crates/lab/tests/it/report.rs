//! `mocapd report` on a small benchmark made here: a few short simulated trials of a loose
//! and a tight garment, the committed constant-output ONNX fixtures as the hybrid and
//! end-to-end models. Its numbers are checked against an independent Python computation on
//! the dumped per-frame outputs (tests/python/report_check.py, to 1e-6), against `mocapd
//! eval`'s code path, and its seen-test split against the one `mocapd dataset` writes.

use crate::learned_support;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::AtomicBool;

use learned_support::{fixture, repo, venv_python};
use mocap_infer::assign_seen_splits;
use mocap_lab::commands::{DatasetOptions, dataset, evaluate_files};
use mocap_lab::report::{ReportOptions, run};
use mocap_lab::simulate::manifest::{MANIFEST, MANIFEST_FORMAT, Manifest, ManifestEntry};
use mocap_lab::simulate::record_trial;
use mocap_lab::simulate::trial::{LoadedClip, MotionChoice, TrialPlan};
use mocap_lab::splits::{Category, HoldOuts, Split};
use mocap_pipeline::EstimatorKind;
use mocap_recording::{RecordingWriter, WriterOptions};
use mocap_service::EstimatorChoice;
use mocap_sim::{Looseness, MotionKind};
use serde_json::Value;

/// Seconds of motion per trial (after the 3 s hold): long enough for a spectrum.
const SECONDS: f64 = 9.0;
const BENCHMARK_SEED: u64 = 5;

/// The loose benchmark's trials: eight seen (two land in the test split), three unseen.
const LOOSE: [(&str, u32, MotionKind); 11] = [
    ("s01_upper-arm-lifts_r1", 1, MotionKind::UpperArmLifts),
    ("s02_upper-arm-lifts_r1", 2, MotionKind::UpperArmLifts),
    ("s03_upper-arm-lifts_r1", 3, MotionKind::UpperArmLifts),
    ("s04_boxing_r1", 4, MotionKind::Boxing),
    ("s05_walking_r1", 5, MotionKind::Walking),
    ("s06_arm-swings_r1", 6, MotionKind::ArmSwings),
    ("s07_lower-arm-lifts_r1", 7, MotionKind::LowerArmLifts),
    ("s08_boxing_r1", 8, MotionKind::Boxing),
    ("s11_upper-arm-lifts_r1", 11, MotionKind::UpperArmLifts),
    ("s12_walking_r1", 12, MotionKind::Walking),
    ("s09_arbitrary", 9, MotionKind::Arbitrary),
];
/// Two real walking excerpts (CMU performers 002 and 007; tests/fixtures/cmu) in the loose
/// benchmark: held-out CMU trials, by the paper-style rule, for the clip-by-clip table.
const LOOSE_CLIPS: [(&str, u32, &str); 2] = [
    ("s11_bvh_002_01", 11, "cmu/002_01_walk_excerpt.bvh"),
    ("s12_bvh_007_03", 12, "cmu/007_03_walk_excerpt.bvh"),
];
const TIGHT: [(&str, u32, MotionKind); 4] = [
    ("s01_boxing_r1", 1, MotionKind::Boxing),
    ("s02_upper-arm-lifts_r1", 2, MotionKind::UpperArmLifts),
    ("s03_walking_r1", 3, MotionKind::Walking),
    ("s11_arm-swings_r1", 11, MotionKind::ArmSwings),
];

struct Fixture {
    root: PathBuf,
    loose: PathBuf,
    tight: PathBuf,
    models: PathBuf,
    /// A split seed that puts an upper-arm-lifts trial in the loose test split.
    split_seed: u64,
}

fn write_benchmark(
    dir: &Path,
    looseness: Looseness,
    trials: &[(&str, u32, MotionKind)],
    clips: &[(&str, u32, &str)],
) {
    std::fs::create_dir_all(dir).unwrap();
    let mut entries = Vec::new();
    let procedural = trials
        .iter()
        .map(|&(id, subject, kind)| (id, subject, MotionChoice::Procedural(kind)));
    let played = clips.iter().map(|&(id, subject, file)| {
        let clip = LoadedClip::load(&mocap_testdata::fixture(file), None).unwrap();
        (id, subject, MotionChoice::Bvh(std::sync::Arc::new(clip)))
    });
    for (i, (id, subject, motion)) in procedural.chain(played).enumerate() {
        let (bvh_file, clip, performer) = match &motion {
            MotionChoice::Bvh(clip) => (
                Some(clip.path.display().to_string()),
                Some(clip.stem()),
                Some(clip.performer()),
            ),
            MotionChoice::Procedural(_) => (None, None, None),
        };
        let plan = TrialPlan {
            trial_id: id.into(),
            subject,
            population_seed: 0,
            motion,
            seconds: Some(SECONDS),
            seed: BENCHMARK_SEED * 100 + i as u64,
            looseness,
            imus_per_segment: 1,
            garment_family: None,
            mirrored: false,
            time_warp: None,
            category: None,
        };
        let (name, source) = (plan.motion.name(), plan.source());
        let sim = plan.simulation(mocap_sim::DEFAULT_EPOCH_NS).unwrap();
        let file = format!("{id}.mcap");
        let writer = RecordingWriter::create(dir.join(&file), WriterOptions::offline()).unwrap();
        let mut garment_family = String::new();
        for (name, meta) in plan.metadata(&sim) {
            if name == "trial" {
                garment_family = meta["garment_family"].clone();
            }
            writer.write_metadata(name, meta).unwrap();
        }
        let counts = record_trial(sim, &writer, &AtomicBool::new(false), || {}).unwrap();
        let summary = writer.finish().unwrap();
        let unseen = mocap_lab::splits::is_unseen(&subject.to_string(), name);
        entries.push(ManifestEntry {
            file,
            trial_id: id.into(),
            subject,
            motion: name.into(),
            bvh_file,
            clip,
            performer,
            source: source.into(),
            seed: plan.seed,
            looseness,
            imus_per_segment: 1,
            seconds: Some(SECONDS),
            duration_s: counts.duration_s,
            datagrams: counts.datagrams,
            truth_frames: counts.truth_frames,
            bytes: summary.bytes,
            garment_family,
            mirrored: false,
            time_warp: None,
            split: if unseen { Split::Test } else { Split::Train },
            category: if name == "bvh" {
                Category::TestCmu
            } else if unseen {
                Category::TestSubjects
            } else {
                Category::Train
            },
        });
    }
    let manifest = Manifest {
        format: MANIFEST_FORMAT.into(),
        generator: "report test".into(),
        seed: BENCHMARK_SEED,
        population_seed: 0,
        looseness,
        imus_per_segment: 1,
        categories: None,
        planned_trials: entries.len(),
        complete: true,
        total_duration_s: entries.iter().map(|e| e.duration_s).sum(),
        split_rule: "test".into(),
        holdouts: HoldOuts::default(),
        train_clip_subjects: mocap_lab::simulate::plan::SUBJECTS_PER_CLIP,
        trials: entries,
        excluded_clips: Vec::new(),
    };
    let text = serde_json::to_string_pretty(&manifest).unwrap();
    std::fs::write(dir.join(MANIFEST), text).unwrap();
}

fn fixture_set() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let root = learned_support::scratch("report");
        let (loose, tight, models) = (root.join("loose"), root.join("tight"), root.join("models"));
        write_benchmark(&loose, Looseness::Loose, &LOOSE, &LOOSE_CLIPS);
        write_benchmark(&tight, Looseness::Tight, &TIGHT, &[]);
        std::fs::create_dir_all(&models).unwrap();
        for name in ["tilt_hybrid.onnx", "zero_e2e.onnx"] {
            std::fs::copy(fixture(name), models.join(name)).unwrap();
        }
        std::fs::write(models.join("broken.onnx"), b"not a model").unwrap();
        let seen: Vec<&str> = LOOSE
            .iter()
            .filter(|(_, s, k)| !mocap_lab::splits::is_unseen(&s.to_string(), k.name()))
            .map(|(id, _, _)| *id)
            .collect();
        let split_seed = (0..1000)
            .find(|&seed| {
                let splits = assign_seen_splits(&seen, seed);
                seen.iter()
                    .zip(&splits)
                    .any(|(id, s)| *s == mocap_infer::Split::Test && id.contains("upper-arm-lifts"))
            })
            .expect("some seed puts an arm-lift trial in the test split");
        Fixture {
            root,
            loose,
            tight,
            models,
            split_seed,
        }
    })
}

fn report_args(f: &Fixture, name: &str) -> ReportOptions {
    let out = f.root.join(name);
    ReportOptions {
        benchmark: f.loose.clone(),
        out: out.join("docs"),
        models: f.models.clone(),
        extra_benchmarks: vec![f.tight.clone()],
        compare: None,
        split_seed: f.split_seed,
        max_trials: None,
        dump: Some(out.join("dump")),
        jobs: Some(2),
    }
}

fn read_json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn the_report_is_recomputed_independently_and_splits_as_the_dataset_does() {
    let f = fixture_set();
    let args = report_args(f, "full");
    let summary = run(&args, &AtomicBool::new(false)).unwrap();
    let report = std::fs::read_to_string(&summary.report).unwrap();
    let figures = read_json(summary.figures_json.as_ref().unwrap());

    // Provenance: the command and the seeds are in the report.
    assert!(report.contains(&args.command_line()), "{report}");
    assert!(report.contains(&format!("split seed {}", f.split_seed)));
    assert!(report.contains(&format!(
        "benchmark seed {BENCHMARK_SEED}, population seed 0"
    )));
    assert!(report.contains("mocapd simulate --benchmark"));
    assert!(
        report.contains("broken.onnx"),
        "unreadable models are listed"
    );

    // Table I: all three estimators ran on the loose benchmark.
    let table1 = figures["table1"].as_array().unwrap();
    let estimators: Vec<&str> = table1
        .iter()
        .map(|c| c["estimator"].as_str().unwrap())
        .collect();
    assert_eq!(estimators, ["baseline", "hybrid", "e2e"]);
    for cell in table1 {
        assert!(cell.get("not_run").is_none(), "{cell}");
        assert!(cell["seen"]["rmse_deg"].as_f64().unwrap() > 0.0);
        assert!(cell["unseen"]["joint_frames"].as_u64().unwrap() > 0);
    }

    // Rows without data or model are "not run" with the reason; the tight row ran.
    let rows = figures["rows"].as_array().unwrap();
    let row = |label: &str| {
        rows.iter()
            .find(|r| r["label"] == label)
            .unwrap_or_else(|| panic!("{label}"))
    };
    let reason = |label: &str, cell: usize| {
        row(label)["cells"][cell]["not_run"]
            .as_str()
            .unwrap_or_default()
            .to_string()
    };
    assert!(reason("loose · 2 IMUs · IR off", 0).contains("no benchmark of loose · 2 IMUs"));
    assert!(reason("loose · 1 IMU · IR off", 1).contains("no hybrid model"));
    assert!(reason("loose · 1 IMU · IR off", 2).contains("IR off"));
    assert!(reason("extreme · 1 IMU · IR on", 2).contains("extreme"));
    for cell in row("tight · 1 IMU · IR on")["cells"].as_array().unwrap() {
        assert!(cell["seen"]["rmse_deg"].as_f64().is_some(), "{cell}");
    }
    assert!(report.contains("not run [1]"));

    // The two walking excerpts are held-out CMU trials, shown performer by performer and
    // clip by clip (report_check.py recomputes every such figure below).
    let clips = &report[report
        .find("## Held-out CMU performers, clip by clip")
        .expect("the section")..];
    for (performer, clip) in [
        ("002", "002_01_walk_excerpt"),
        ("007", "007_03_walk_excerpt"),
    ] {
        let pooled = table_row(
            clips,
            &format!("| loose · 1 IMU · IR on | **{performer}, all clips** |"),
        );
        let single = table_row(clips, &format!("| loose · 1 IMU · IR on | {clip} |"));
        assert_eq!(pooled[2..], single[2..], "one clip per performer: {clips}");
        assert!(single[5].contains("° ("), "{single:?}");
    }
    let groups: Vec<&str> = figures["groups"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|g| g["row"] == "loose · 1 IMU · IR on")
        .map(|g| g["group"].as_str().unwrap())
        .collect();
    assert!(
        groups.contains(&"test_cmu") && groups.contains(&"cmu 002_01_walk_excerpt"),
        "{groups:?}"
    );

    // Fig. 8 shows a seen-test arm-lift trial; every figure was drawn.
    let profile_trial = figures["fig8"]["trial_id"].as_str().unwrap();
    assert!(profile_trial.contains("upper-arm-lifts"), "{profile_trial}");
    let img = args.out.join("img/report");
    for file in [
        "fig7_seen",
        "fig7_unseen",
        "fig8_right_shoulder",
        "fig9_seen",
        "fig9_unseen",
    ] {
        let svg = std::fs::read_to_string(img.join(format!("{file}.svg"))).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("e2e"), "{file}");
        assert!(report.contains(&format!("img/report/{file}.svg")), "{file}");
    }

    // The seen-test trials are exactly the dataset's test split with the same seed.
    let data_dir = f.root.join("full/dataset");
    let dataset_args = DatasetOptions {
        inputs: vec![f.loose.clone()],
        out: data_dir.clone(),
        split_seed: f.split_seed,
    };
    assert!(dataset(&dataset_args, &AtomicBool::new(false)).unwrap());
    let mut dataset_split: Vec<(String, String)> =
        read_json(&data_dir.join("manifest.json"))["trials"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|t| t["split"] == "test")
            .map(|t| {
                let seen = t["category"] == "test_seen";
                (
                    t["trial_id"].as_str().unwrap().to_owned(),
                    if seen { "seen" } else { "unseen" }.to_owned(),
                )
            })
            .collect();
    let mut report_split: Vec<(String, String)> = figures["trials"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["benchmark"] == "loose-1imu")
        .map(|t| {
            (
                t["trial_id"].as_str().unwrap().to_owned(),
                t["split"].as_str().unwrap().to_owned(),
            )
        })
        .collect();
    dataset_split.sort();
    report_split.sort();
    assert_eq!(report_split, dataset_split);

    // Table I's baseline figures are what `mocapd eval` computes on the same trials.
    for (split, key) in [("seen", "seen"), ("unseen", "unseen")] {
        let files: Vec<PathBuf> = report_split
            .iter()
            .filter(|(_, s)| s == split)
            .map(|(id, _)| f.loose.join(format!("{id}.mcap")))
            .collect();
        let baseline = EstimatorChoice {
            kind: Some(EstimatorKind::Baseline),
            ..EstimatorChoice::default()
        };
        let eval = evaluate_files(&files, &baseline).unwrap();
        let ours = table1[0][key]["rmse_deg"].as_f64().unwrap();
        let theirs = eval.errors.overall.euler_rmse_deg.unwrap();
        assert!(
            (ours - theirs).abs() < 1e-9,
            "{split}: {ours} vs eval {theirs}"
        );
    }

    // An independent recomputation from the dumped frames: numpy, to 1e-6.
    let Some(python) = venv_python("report") else {
        return;
    };
    let script = repo().join("tests/python/report_check.py");
    let output = std::process::Command::new(python)
        .arg(&script)
        .arg(args.dump.as_ref().unwrap())
        .arg(&summary.report)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "report_check.py failed:\n{stdout}\n{stderr}"
    );
    assert!(stdout.contains("checked"), "{stdout}");
    eprintln!("{stdout}");
}

#[test]
fn without_models_the_learned_rows_are_not_run_and_the_numbers_do_not_depend_on_jobs() {
    let f = fixture_set();
    let mut args = report_args(f, "baseline-only");
    args.models = f.root.join("no-such-folder");
    args.extra_benchmarks.clear();
    args.max_trials = Some(2);
    args.jobs = Some(1);
    let one = run(&args, &AtomicBool::new(false)).unwrap();
    let report = std::fs::read_to_string(&one.report).unwrap();
    let figures = read_json(one.figures_json.as_ref().unwrap());
    let table1 = figures["table1"].as_array().unwrap();
    assert!(table1[0].get("not_run").is_none());
    for cell in &table1[1..] {
        assert!(
            cell["not_run"]
                .as_str()
                .unwrap()
                .contains("no models folder"),
            "{cell}"
        );
    }
    assert!(report.contains("no models folder"));
    assert!(report.contains("--max-trials 2"));
    let seen = figures["trials"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t["split"] == "seen")
        .count();
    assert_eq!(seen, 2, "both seen-test trials, capped at 2");

    args.jobs = Some(2);
    let two = run(&args, &AtomicBool::new(false)).unwrap();
    let again = read_json(two.figures_json.as_ref().unwrap());
    assert_eq!(figures["table1"], again["table1"]);
    assert_eq!(figures["fig7"], again["fig7"]);
}

/// The cells of the Markdown table row that starts with `prefix` in `section`.
fn table_row<'a>(section: &'a str, prefix: &str) -> Vec<&'a str> {
    let line = section
        .lines()
        .find(|l| l.starts_with(prefix))
        .unwrap_or_else(|| panic!("no row {prefix:?} in\n{section}"));
    line.trim_matches('|').split('|').map(str::trim).collect()
}

#[test]
fn compared_models_score_as_the_same_file_does_in_the_estimator_rows() {
    let f = fixture_set();
    let mut args = report_args(f, "compare");
    let compare = f.root.join("compare/models");
    std::fs::create_dir_all(&compare).unwrap();
    // The end-to-end model of the main rows, under another name, and a file that is no model.
    std::fs::copy(fixture("zero_e2e.onnx"), compare.join("same_e2e.onnx")).unwrap();
    std::fs::write(compare.join("junk.onnx"), b"junk").unwrap();
    args.compare = Some(compare.clone());
    args.dump = None;
    let summary = run(&args, &AtomicBool::new(false)).unwrap();
    let report = std::fs::read_to_string(&summary.report).unwrap();
    assert!(report.contains(&format!("--compare {}", compare.display())));
    let section = &report[report.find("## Forms compared").expect("the section")..];
    let section = &section[..section[3..].find("\n## ").unwrap() + 3];
    let listed = table_row(section, "| `same_e2e.onnx`");
    assert_eq!(listed[1..3], ["e2e", "absolute · MLP"], "{section}");
    assert!(section.contains("junk.onnx"), "unreadable files are listed");
    // Every category of both garments: the compared file's figure and change are the
    // end-to-end column's of the category table (the same file on the same frames).
    let categories = &report[report.find("## By category").unwrap()..];
    for (garment, category) in [
        ("loose · 1 IMU", "test_subjects"),
        ("tight · 1 IMU", "test_subjects"),
    ] {
        let ours = table_row(section, &format!("| {garment} | {category} |"));
        let theirs = table_row(categories, &format!("| {garment} · IR on | {category} |"));
        assert_eq!(ours[2..4], theirs[2..4], "trials and baseline");
        assert_eq!(
            ours[4], theirs[5],
            "{garment} {category}: compared vs end-to-end"
        );
        assert!(ours[4].contains("° ("), "{ours:?}");
    }

    args.compare = Some(f.root.join("compare/no-such-folder"));
    let error = run(&args, &AtomicBool::new(false)).unwrap_err().to_string();
    assert!(
        error.contains("--compare") && error.contains("no-such-folder"),
        "{error}"
    );
}
