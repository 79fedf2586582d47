//! Forward kinematics against hand-computed poses and against a plain 4×4-matrix reference
//! written from the BVH definition, on a real CMU excerpt.

use approx::assert_relative_eq;
use mocap_bvh::{Bvh, Channel};
use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

fn rig(channels: &str, values: &str) -> Bvh {
    let text = format!(
        "HIERARCHY\nROOT Root\n{{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition {channels}\n \
         JOINT Arm\n {{\n  OFFSET 0 10 0\n  CHANNELS 1 Xrotation\n  JOINT Hand\n  {{\n   OFFSET 0 0 5\n  }}\n }}\n}}\n\
         MOTION\nFrames: 1\nFrame Time: 0.01\n{values}\n"
    );
    Bvh::parse(&text).unwrap()
}

#[test]
fn positions_follow_offsets_and_rotations_by_hand() {
    // Root at (1, 2, 3) turned 90° about z; the arm turns 90° about its x.
    let bvh = rig("Zrotation Yrotation Xrotation", "1 2 3 90 0 0 90");
    let pose = bvh.pose(0).unwrap();
    // Arm: root + Rz(90)·(0, 10, 0) = (1 − 10, 2, 3).
    assert_relative_eq!(
        pose.position[1],
        Vector3::new(-9.0, 2.0, 3.0),
        epsilon = 1e-12
    );
    // Hand: arm + Rz(90)·Rx(90)·(0, 0, 5) = arm + Rz(90)·(0, −5, 0) = arm + (5, 0, 0).
    assert_relative_eq!(
        pose.position[2],
        Vector3::new(-4.0, 2.0, 3.0),
        epsilon = 1e-12
    );
    // The hand's frame: its z axis (Rz·Rx·z) = Rz·(0, −1, 0) = (1, 0, 0).
    assert_relative_eq!(
        pose.q_file_joint[2] * Vector3::z(),
        Vector3::x(),
        epsilon = 1e-12
    );
}

#[test]
fn rotation_channels_compose_in_the_order_listed() {
    // Zrotation 90 then Xrotation 90 (R = Rz·Rx) versus Xrotation then Zrotation (R = Rx·Rz):
    // the arm's offset (0, 10, 0) goes to Rz·Rx·y = Rz·z = z, and to Rx·Rz·y = Rx·(−x) = −x.
    let z_then_x = rig("Zrotation Xrotation Yrotation", "0 0 0 90 90 0 0");
    let x_then_z = rig("Xrotation Zrotation Yrotation", "0 0 0 90 90 0 0");
    assert_relative_eq!(
        z_then_x.pose(0).unwrap().position[1],
        Vector3::new(0.0, 0.0, 10.0),
        epsilon = 1e-12
    );
    assert_relative_eq!(
        x_then_z.pose(0).unwrap().position[1],
        Vector3::new(-10.0, 0.0, 0.0),
        epsilon = 1e-12
    );
}

#[test]
fn position_channels_add_to_the_offset() {
    let text = "HIERARCHY\nROOT R\n{\nOFFSET 1 1 1\nCHANNELS 3 Zposition Xposition Yposition\n}\n\
                MOTION\nFrames: 1\nFrame Time: 0.1\n3 1 2\n";
    let pose = Bvh::parse(text).unwrap().pose(0).unwrap();
    assert_eq!(pose.position[0], Vector3::new(2.0, 3.0, 4.0));
}

/// The textbook rotation matrices, written out (no quaternion in sight).
fn rotation_matrix(channel: Channel, degrees: f64) -> Matrix3<f64> {
    let (sin, cos) = degrees.to_radians().sin_cos();
    match channel {
        Channel::RotationX => Matrix3::new(1.0, 0.0, 0.0, 0.0, cos, -sin, 0.0, sin, cos),
        Channel::RotationY => Matrix3::new(cos, 0.0, sin, 0.0, 1.0, 0.0, -sin, 0.0, cos),
        Channel::RotationZ => Matrix3::new(cos, -sin, 0.0, sin, cos, 0.0, 0.0, 0.0, 1.0),
        _ => Matrix3::identity(),
    }
}

/// BVH by the book: `M_joint = M_parent · T(offset + position channels) · R_c1 · R_c2 · R_c3`.
fn reference_transforms(bvh: &Bvh, frame: usize) -> Vec<Matrix4<f64>> {
    let values = bvh.frame(frame).unwrap();
    let mut transforms: Vec<Matrix4<f64>> = Vec::new();
    for joint in bvh.joints() {
        let mut local = Matrix4::new_translation(&joint.offset());
        for (index, &channel) in joint.channels().iter().enumerate() {
            let value = values[joint.first_channel() + index];
            let step = if channel.is_rotation() {
                rotation_matrix(channel, value).to_homogeneous()
            } else {
                Matrix4::new_translation(&(channel.axis() * value))
            };
            local *= step;
        }
        let parent = joint
            .parent()
            .map_or(Matrix4::identity(), |parent| transforms[parent]);
        transforms.push(parent * local);
    }
    transforms
}

#[test]
fn matches_a_matrix_reference_on_every_joint_and_frame_of_a_real_clip() {
    // Position channels only on the root here, so translation-then-rotations is unambiguous.
    let text =
        std::fs::read_to_string(mocap_testdata::fixture("cmu/002_01_walk_excerpt.bvh")).unwrap();
    let bvh = Bvh::parse(&text).unwrap();
    assert_eq!(bvh.joints().len(), 101);
    for frame in 0..bvh.frame_count() {
        let pose = bvh.pose(frame).unwrap();
        for (index, expected) in reference_transforms(&bvh, frame).iter().enumerate() {
            let position = expected * Vector4::new(0.0, 0.0, 0.0, 1.0);
            assert_relative_eq!(pose.position[index], position.xyz(), epsilon = 1e-9);
            let rotation = pose.q_file_joint[index].to_rotation_matrix();
            assert_relative_eq!(
                *rotation.matrix(),
                expected.fixed_view::<3, 3>(0, 0).into_owned(),
                epsilon = 1e-12
            );
        }
    }
}

#[test]
fn pose_into_reuses_its_buffer_and_refuses_frames_past_the_end() {
    let bvh = rig("Zrotation Yrotation Xrotation", "1 2 3 90 0 0 90");
    let mut pose = bvh.pose(0).unwrap();
    let before = pose.clone();
    assert!(!bvh.pose_into(1, &mut pose));
    assert_eq!(pose, before);
    assert!(bvh.pose_into(0, &mut pose));
    assert_eq!(pose, before);
    assert!(bvh.pose(1).is_none());
}
