//! Per-frame cost of the rotation chain on the default bodies: Eq. 2 (joint rotations from 13
//! or 26 sensor orientations), Eq. 3 (displacement labels), forward kinematics, and scoring a
//! frame's 12 joints. Run: `cargo bench -p mocap-kinematics --bench kinematics`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use mocap_kinematics::{
    ErrorAccumulator, RotationChain, SegmentPose, Skeleton, forward_kinematics, from_euler_zyx_deg,
    segment_orientations_from_joints,
};
use nalgebra::{Point3, UnitQuaternion};

type Rotation = UnitQuaternion<f64>;

/// One frame of a plausible pose and the sensor readings it produces, with displacements
/// away from the nominal mounts (so nothing is the identity).
struct Frame {
    joints: Vec<Rotation>,
    q_earth_sensor: Vec<Option<Rotation>>,
    q_segment_sensor: Vec<Rotation>,
}

fn frame(skeleton: &Skeleton) -> Frame {
    let joints: Vec<Rotation> = (0..skeleton.joint_count())
        .map(|k| {
            let k = k as f64;
            from_euler_zyx_deg([10.0 + 7.0 * k, -20.0 + 3.0 * k, 30.0 - 5.0 * k])
        })
        .collect();
    let q_earth_root = from_euler_zyx_deg([63.0, 4.0, -2.0]);
    let mut q_earth_segment = vec![Rotation::identity(); skeleton.segment_count()];
    segment_orientations_from_joints(skeleton, &q_earth_root, &joints, &mut q_earth_segment)
        .expect("sized from the skeleton");
    let q_segment_sensor: Vec<Rotation> = skeleton
        .imu_slots()
        .map(|imu| {
            let slip = imu.imu as f64;
            imu.slot.q_segment_sensor * from_euler_zyx_deg([slip, -0.5 * slip, 2.0])
        })
        .collect();
    let q_earth_sensor = skeleton
        .imu_slots()
        .map(|imu| Some(q_earth_segment[imu.segment] * q_segment_sensor[imu.imu]))
        .collect();
    Frame {
        joints,
        q_earth_sensor,
        q_segment_sensor,
    }
}

fn bench_layout(c: &mut Criterion, label: &str, skeleton: Skeleton) {
    let frame = frame(&skeleton);
    let mut chain = RotationChain::new(skeleton.clone());
    let mut joints_out = vec![None; skeleton.joint_count()];
    let mut labels_out = vec![None; skeleton.imu_count()];

    c.bench_function(&format!("eq2_joint_rotations/{label}"), |b| {
        b.iter(|| {
            chain
                .joint_rotations(
                    black_box(&frame.q_earth_sensor),
                    black_box(&frame.q_segment_sensor),
                    &mut joints_out,
                )
                .expect("sized from the skeleton");
            black_box(&joints_out);
        })
    });
    c.bench_function(&format!("eq3_displacement_labels/{label}"), |b| {
        b.iter(|| {
            chain
                .displacement_labels(
                    black_box(&frame.joints),
                    black_box(&frame.q_earth_sensor),
                    black_box(&frame.q_segment_sensor),
                    &mut labels_out,
                )
                .expect("sized from the skeleton");
            black_box(&labels_out);
        })
    });
}

fn kinematics(c: &mut Criterion) {
    bench_layout(c, "default_13", Skeleton::default_13());
    bench_layout(c, "default_13_2imu", Skeleton::default_13_2imu());

    let skeleton = Skeleton::default_13();
    let frame = frame(&skeleton);
    let mut poses = vec![SegmentPose::default(); skeleton.segment_count()];
    let q_earth_root = from_euler_zyx_deg([63.0, 4.0, -2.0]);
    c.bench_function("forward_kinematics/default_13", |b| {
        b.iter(|| {
            forward_kinematics(
                &skeleton,
                black_box(&q_earth_root),
                &Point3::new(0.0, 0.0, 1.43),
                black_box(&frame.joints),
                &mut poses,
            )
            .expect("sized from the skeleton");
            black_box(&poses);
        })
    });

    let truth: Vec<Option<Rotation>> = frame.joints.iter().copied().map(Some).collect();
    let estimated: Vec<Option<Rotation>> = frame
        .joints
        .iter()
        .map(|q| Some(q * from_euler_zyx_deg([3.0, -2.0, 1.0])))
        .collect();
    let mut errors = ErrorAccumulator::for_skeleton(&skeleton);
    c.bench_function("metrics_add_frame/default_13", |b| {
        b.iter(|| {
            errors
                .add_frame(black_box(&estimated), black_box(&truth))
                .expect("sized from the skeleton")
        })
    });
}

criterion_group!(benches, kinematics);
criterion_main!(benches);
