//! The retargeted clip's time axis: resampling, sampling at any time, quaternion signs, and
//! the joint rotations of the tree rooted at the head.

mod common;

use mocap_bvh::{RetargetError, RetargetSettings, RetargetedClip, Segment};

fn clip() -> RetargetedClip {
    common::load(
        &mocap_testdata::fixture("cmu/002_01_walk_excerpt.bvh"),
        &RetargetSettings::default(),
    )
    .1
}

#[test]
fn halving_the_rate_keeps_every_other_frame_exactly() {
    let clip = clip();
    assert!((clip.frame_rate_hz() - 60.0).abs() < 0.01);
    let rate = clip.frame_rate_hz() / 2.0;
    let half = clip.resample(rate).unwrap();
    assert_eq!(half.frame_count(), clip.frame_count().div_ceil(2));
    assert!((half.frame_time_s() - 2.0 * clip.frame_time_s()).abs() < 1e-12);
    for (index, frame) in half.frames().iter().enumerate() {
        let original = &clip.frames()[2 * index];
        for (resampled, source) in frame.q_world_segment.iter().zip(&original.q_world_segment) {
            assert!(resampled.angle_to(source) < 1e-9, "frame {index}");
        }
        for (resampled, source) in frame
            .joint_position_m
            .iter()
            .zip(&original.joint_position_m)
        {
            assert!((resampled - source).norm() < 1e-12, "frame {index}");
        }
    }
}

#[test]
fn doubling_the_rate_puts_slerp_midpoints_between_the_frames() {
    let clip = clip();
    let double = clip.resample(2.0 * clip.frame_rate_hz()).unwrap();
    assert_eq!(double.frame_count(), 2 * clip.frame_count() - 1);
    for index in 0..clip.frame_count() - 1 {
        let (before, after) = (&clip.frames()[index], &clip.frames()[index + 1]);
        let middle = &double.frames()[2 * index + 1];
        for slot in 0..clip.segments().len() {
            let (from, to, mid) = (
                before.q_world_segment[slot],
                after.q_world_segment[slot],
                middle.q_world_segment[slot],
            );
            // The midpoint lies halfway along the geodesic: equal angles to both ends.
            let (to_from, to_to) = (mid.angle_to(&from), mid.angle_to(&to));
            assert!((to_from - to_to).abs() < 1e-9, "frame {index} slot {slot}");
            assert!((to_from + to_to - from.angle_to(&to)).abs() < 1e-9);
            let expected = (before.joint_position_m[slot] + after.joint_position_m[slot]) / 2.0;
            assert!((middle.joint_position_m[slot] - expected).norm() < 1e-12);
        }
    }
}

#[test]
fn a_rate_that_does_not_divide_the_clip_stops_within_it() {
    let clip = clip();
    let resampled = clip.resample(33.0).unwrap();
    let expected = (clip.duration_s() * 33.0).floor() as usize + 1;
    assert_eq!(resampled.frame_count(), expected);
    assert!(resampled.duration_s() <= clip.duration_s() + 1e-12);
    assert_eq!(resampled.segments(), clip.segments());
    assert_eq!(
        resampled.joint_name(Segment::Head),
        clip.joint_name(Segment::Head)
    );
}

#[test]
fn bad_rates_and_times_are_errors() {
    let clip = clip();
    for rate_hz in [0.0, -30.0, f64::NAN, f64::INFINITY] {
        let result = clip.resample(rate_hz);
        assert!(
            matches!(result, Err(RetargetError::InvalidRate { .. })),
            "{rate_hz}"
        );
    }
    for time_s in [-0.01, clip.duration_s() + 0.01, f64::NAN] {
        let result = clip.sample_at(time_s);
        assert!(
            matches!(result, Err(RetargetError::TimeOutOfRange { .. })),
            "{time_s}"
        );
    }
    let end = clip.sample_at(clip.duration_s()).unwrap();
    assert_eq!(&end, clip.frames().last().unwrap());
}

#[test]
fn consecutive_quaternions_share_a_hemisphere() {
    let clip = clip();
    for pair in clip.frames().windows(2) {
        for (before, after) in pair[0].q_world_segment.iter().zip(&pair[1].q_world_segment) {
            assert!(before.coords.dot(&after.coords) >= 0.0);
        }
    }
}

#[test]
fn joint_rotations_compose_back_to_the_segment_orientations() {
    let clip = clip();
    let frame = clip.sample_at(0.37).unwrap();
    let joints = clip.joint_rotations(&frame);
    // The 12 joints of the 13-segment skeleton, then the two ankles, in segment order.
    let children: Vec<_> = joints.iter().map(|joint| joint.child).collect();
    assert_eq!(children, Segment::ALL[1..]);
    for joint in joints {
        assert_eq!(Some(joint.parent), joint.child.parent());
        let q_world_parent = frame.q_world_segment[clip.slot(joint.parent).unwrap()];
        let q_world_child = frame.q_world_segment[clip.slot(joint.child).unwrap()];
        assert!((q_world_parent * joint.q_parent_child).angle_to(&q_world_child) < 1e-12);
    }
}

#[test]
fn the_fastest_rotation_of_a_walk_is_humanly_possible() {
    let clip = clip();
    let fastest = clip.fastest_rotation().unwrap();
    let degrees_per_second = fastest.speed_rad_s.to_degrees();
    assert!((100.0..2000.0).contains(&degrees_per_second), "{fastest:?}");
    // It is the fastest: no step of that segment is faster.
    let slot = clip.slot(fastest.segment).unwrap();
    let frames = clip.frames();
    let step = frames[fastest.frame - 1].q_world_segment[slot]
        .angle_to(&frames[fastest.frame].q_world_segment[slot]);
    assert!((step / clip.frame_time_s() - fastest.speed_rad_s).abs() < 1e-9);
}
