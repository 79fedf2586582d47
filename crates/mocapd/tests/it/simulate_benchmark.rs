//! `mocapd simulate --benchmark`, interrupted with SIGINT once trials are complete: no
//! partial file is left, the manifest lists exactly the finished files, each is a complete
//! recording, and a listed trial regenerates byte for byte with plain `mocapd simulate`.

use crate::recording_support;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use mocap_lab::simulate::benchmark::BenchmarkSettings;
use mocap_lab::simulate::manifest::{MANIFEST, Manifest};
use mocap_lab::simulate::plan::plan;
use mocap_lab::splits::{Category, HoldOuts};
use mocap_recording::{RecordingReader, topic};
use mocap_sim::Looseness;
use recording_support::{payload_digest, scratch_dir};

fn datagram_digest(path: &Path) -> String {
    let reader = RecordingReader::open(path).unwrap();
    let payloads: Vec<Vec<u8>> = reader
        .messages(Some(&[topic::GARMENT_DATAGRAM.name]))
        .unwrap()
        .map(|m| m.unwrap().data)
        .collect();
    payload_digest(payloads.iter().map(Vec::as_slice))
}

/// The settings [`run_and_interrupt`] runs the benchmark with (every category planned).
fn settings_of(dir: &Path) -> BenchmarkSettings {
    BenchmarkSettings {
        dir: dir.to_path_buf(),
        seed: 21,
        population_seed: 0,
        looseness: Looseness::Tight,
        imus_per_segment: 1,
        bvh_dir: None,
        rig: None,
        jobs: 2,
        categories: None,
        train_clip_subjects: mocap_lab::simulate::plan::SUBJECTS_PER_CLIP,
    }
}

fn read_manifest(dir: &Path) -> Option<Manifest> {
    serde_json::from_str(&std::fs::read_to_string(dir.join(MANIFEST)).ok()?).ok()
}

/// Start the benchmark in `dir`, wait until its manifest lists more than `listed` trials,
/// interrupt it with SIGINT; its stdout.
fn run_and_interrupt(dir: &Path, listed: usize) -> String {
    run_and_interrupt_with(dir, listed, &[])
}

/// [`run_and_interrupt`] with more `mocapd simulate` arguments.
pub fn run_and_interrupt_with(dir: &Path, listed: usize, extra: &[&str]) -> String {
    let child = Command::new(env!("CARGO_BIN_EXE_mocapd"))
        .args([
            "simulate",
            "--benchmark",
            dir.to_str().unwrap(),
            "--no-bvh",
            "--jobs",
            "2",
        ])
        .args(["--seed", "21", "--looseness", "tight"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(600);
    while read_manifest(dir).is_none_or(|m| m.trials.len() <= listed) {
        assert!(Instant::now() < deadline, "no trial finished in 10 minutes");
        std::thread::sleep(Duration::from_millis(50));
    }
    // Mid-trial on both workers: the trials are 20 s of motion each.
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let output = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(130), "{stdout} {stderr}");
    assert!(stdout.contains("interrupted"), "{stdout}");
    stdout
}

#[test]
fn an_interrupted_benchmark_leaves_only_complete_listed_trials_and_resumes() {
    let dir = scratch_dir("benchmark-interrupt");
    run_and_interrupt(&dir, 0);

    let manifest = read_manifest(&dir).expect("a manifest after the interruption");
    assert!(!manifest.complete);
    let settings = settings_of(&dir);
    assert_eq!(
        manifest.planned_trials,
        plan(&settings, &HoldOuts::default(), &[]).len()
    );
    assert_eq!(manifest.holdouts, HoldOuts::default());
    assert!(manifest.trials.len() < manifest.planned_trials);
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|name| name != MANIFEST)
        .collect();
    files.sort();
    let listed: Vec<String> = manifest.trials.iter().map(|t| t.file.clone()).collect();
    assert_eq!(
        files, listed,
        "files on disk are exactly the listed ones (no .partial)"
    );
    for trial in &manifest.trials {
        let reader = RecordingReader::open(dir.join(&trial.file)).unwrap();
        assert!(reader.is_indexed(), "{} is complete", trial.file);
        assert_eq!(
            reader.message_count(topic::GARMENT_DATAGRAM.name),
            trial.datagrams
        );
        assert_eq!(reader.message_count("/truth/joints"), trial.truth_frames);
        assert_eq!(trial.looseness.name(), "tight");
    }

    // A listed trial regenerates exactly from its manifest entry.
    let trial = &manifest.trials[0];
    let again = dir.join("regenerated.mcap");
    let mut args = vec![
        "simulate".to_string(),
        "--out".into(),
        again.to_str().unwrap().into(),
        "--subject".into(),
        trial.subject.to_string(),
        "--motion".into(),
        trial.motion.clone(),
        "--seed".into(),
        trial.seed.to_string(),
        "--looseness".into(),
        "tight".into(),
    ];
    if let Some(seconds) = trial.seconds {
        args.extend(["--seconds".into(), seconds.to_string()]);
    }
    args.extend(["--garment-family".into(), trial.garment_family.clone()]);
    if trial.mirrored {
        args.push("--mirror".into());
    }
    if let Some(warp) = trial.time_warp {
        args.extend(["--time-warp".into(), warp.to_string()]);
    }
    let status = Command::new(env!("CARGO_BIN_EXE_mocapd"))
        .args(&args)
        .status()
        .unwrap();
    assert!(status.success());
    assert_eq!(
        datagram_digest(&again),
        datagram_digest(&dir.join(&trial.file))
    );
    std::fs::remove_file(&again).unwrap();

    // A trial an earlier plan had and this one has not (its hold-outs changed) is listed in
    // the manifest with its file; the next run removes it, so no export reads it.
    let retired = "train_s999_retired.mcap";
    std::fs::copy(dir.join(&trial.file), dir.join(retired)).unwrap();
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(MANIFEST)).unwrap()).unwrap();
    let mut entry = json["trials"][0].clone();
    entry["file"] = retired.into();
    entry["trial_id"] = "train_s999_retired".into();
    json["trials"].as_array_mut().unwrap().push(entry);
    std::fs::write(dir.join(MANIFEST), json.to_string()).unwrap();

    // The same command again keeps the finished trials (untouched) and adds to them.
    let modified = |file: &str| {
        std::fs::metadata(dir.join(file))
            .unwrap()
            .modified()
            .unwrap()
    };
    let before: Vec<_> = manifest
        .trials
        .iter()
        .map(|t| (t.file.clone(), modified(&t.file)))
        .collect();
    // (The manifest on disk lists one more until the run rewrites it.)
    let stdout = run_and_interrupt(&dir, before.len() + 1);
    assert!(
        stdout.contains(&format!(
            " {} kept, 1 no longer planned removed",
            before.len()
        )),
        "{stdout}"
    );
    assert!(!dir.join(retired).exists());
    for (file, time) in &before {
        assert_eq!(modified(file), *time, "{file} was rewritten");
    }
    let resumed = read_manifest(&dir).unwrap();
    assert!(
        before
            .iter()
            .all(|(file, _)| resumed.trials.iter().any(|t| &t.file == file))
    );
}

#[test]
fn a_benchmark_of_chosen_categories_writes_exactly_the_full_plans_trials_of_those() {
    let dir = scratch_dir("benchmark-categories");
    run_and_interrupt_with(&dir, 0, &["--categories", "validation,test_garment"]);
    let manifest = read_manifest(&dir).expect("a manifest after the interruption");
    let settings = settings_of(&dir);
    let full = plan(&settings, &HoldOuts::default(), &[]);
    let chosen = [Category::Validation, Category::TestGarment];
    assert_eq!(manifest.categories.as_deref(), Some(&chosen[..]));
    assert_eq!(
        manifest.planned_trials,
        full.iter().filter(|t| chosen.contains(&t.category)).count()
    );
    assert!(manifest.planned_trials > 0 && manifest.planned_trials < full.len());
    assert!(!manifest.trials.is_empty());
    for trial in &manifest.trials {
        assert!(chosen.contains(&trial.category), "{}", trial.trial_id);
        let planned = full
            .iter()
            .find(|t| t.plan.trial_id == trial.trial_id)
            .expect("a trial of the full plan");
        assert_eq!(trial.seed, planned.plan.seed);
        assert_eq!(trial.subject, planned.plan.subject);
    }
}
