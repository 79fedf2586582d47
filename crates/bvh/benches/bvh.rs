//! Speed of each stage on real CMU clips: parsing (bytes per second), forward kinematics of
//! one frame of the 100-joint rig, retargeting a whole clip, and resampling it to 30 Hz.
//! Uses the largest shared clip (001_01.bvh, 4.1 MB, 1376 frames) when ../shared/data is
//! present, else the committed 007_03 excerpt.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mocap_bvh::{Bvh, Pose, RetargetSettings, RigMapping, retarget};

fn clip_text() -> (String, String) {
    let path = match mocap_testdata::shared_data("motion/cmu") {
        Some(directory) => directory.join("001_01.bvh"),
        None => mocap_testdata::fixture("cmu/007_03_walk_excerpt.bvh"),
    };
    let name = path.file_name().unwrap().to_string_lossy().into_owned();
    (
        name,
        std::fs::read_to_string(path).expect("the clip is readable"),
    )
}

fn bench(criterion: &mut Criterion) {
    let (name, text) = clip_text();
    let bvh = Bvh::parse(&text).unwrap();
    let mapping = RigMapping::cmu();
    let settings = RetargetSettings::default();

    let mut group = criterion.benchmark_group("parse");
    group.throughput(Throughput::Bytes(text.len() as u64));
    group.bench_function(&name, |bencher| bencher.iter(|| Bvh::parse(&text).unwrap()));
    group.finish();

    let mut pose = Pose::default();
    let mut frame = 0;
    criterion.bench_function("forward kinematics, one frame", |bencher| {
        bencher.iter(|| {
            frame = (frame + 1) % bvh.frame_count();
            bvh.pose_into(frame, &mut pose)
        })
    });

    let mut group = criterion.benchmark_group("retarget");
    group.throughput(Throughput::Elements(bvh.frame_count() as u64));
    group.bench_function(&name, |bencher| {
        bencher.iter(|| retarget(&bvh, &mapping, &settings).unwrap())
    });
    let clip = retarget(&bvh, &mapping, &settings).unwrap();
    group.bench_function(format!("{name} resampled to 30 Hz"), |bencher| {
        bencher.iter(|| clip.resample(30.0).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
