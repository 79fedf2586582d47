//! Skeleton files: the shipped bodies against the conventions, and every validation error.

use mocap_kinematics::{Garment, Skeleton, SkeletonError, rest_pose};
use nalgebra::Vector3;

const CONVENTION_ORDER: [(&str, Option<&str>, Option<&str>); 15] = [
    ("head", None, None),
    ("chest", Some("head"), Some("neck")),
    ("pelvis", Some("chest"), Some("lower_back")),
    ("left_upper_arm", Some("chest"), Some("left_shoulder")),
    ("left_forearm", Some("left_upper_arm"), Some("left_elbow")),
    ("left_hand", Some("left_forearm"), Some("left_wrist")),
    ("right_upper_arm", Some("chest"), Some("right_shoulder")),
    (
        "right_forearm",
        Some("right_upper_arm"),
        Some("right_elbow"),
    ),
    ("right_hand", Some("right_forearm"), Some("right_wrist")),
    ("left_thigh", Some("pelvis"), Some("left_hip")),
    ("left_shank", Some("left_thigh"), Some("left_knee")),
    ("right_thigh", Some("pelvis"), Some("right_hip")),
    ("right_shank", Some("right_thigh"), Some("right_knee")),
    ("left_foot", Some("left_shank"), Some("left_ankle")),
    ("right_foot", Some("right_shank"), Some("right_ankle")),
];

fn shipped() -> [(Skeleton, usize, usize); 3] {
    [
        (Skeleton::default_13(), 13, 1),
        (Skeleton::default_13_2imu(), 13, 2),
        (Skeleton::default_15(), 15, 1),
    ]
}

#[test]
fn shipped_bodies_follow_the_conventions_table() {
    for (skeleton, segments, imus_per_segment) in shipped() {
        assert_eq!(skeleton.segment_count(), segments, "{}", skeleton.name());
        assert_eq!(skeleton.joint_count(), segments - 1);
        assert_eq!(skeleton.imu_count(), segments * imus_per_segment);
        assert_eq!(skeleton.ir_count(), segments);
        assert_eq!(skeleton.root(), 0);
        for (index, (name, parent, joint)) in CONVENTION_ORDER[..segments].iter().enumerate() {
            let segment = &skeleton.segments()[index];
            assert_eq!(segment.name(), *name);
            assert_eq!(
                segment.parent().map(|p| skeleton.segments()[p].name()),
                *parent
            );
            assert_eq!(segment.joint_name(), *joint);
            assert_eq!(skeleton.segment_index(name), Some(index));
            assert_eq!(segment.imus().len(), imus_per_segment);
        }
        for joint in skeleton.joints() {
            assert_eq!(joint.child, joint.index + 1);
            assert_eq!(Some(joint.name), CONVENTION_ORDER[joint.child].2);
        }
    }
}

#[test]
fn shipped_bones_point_as_the_t_pose_defines() {
    let skeleton = Skeleton::default_15();
    let expect = |name: &str, direction: [f64; 3], garment: Garment| {
        let segment = &skeleton.segments()[skeleton.segment_index(name).unwrap()];
        assert!(
            (segment.bone_direction().into_inner() - Vector3::from(direction)).norm() < 1e-12,
            "{name}"
        );
        assert_eq!(segment.garment(), garment, "{name}");
    };
    expect("head", [0.0, 0.0, 1.0], Garment::Hat);
    expect("chest", [0.0, 0.0, -1.0], Garment::Jacket);
    expect("pelvis", [0.0, 0.0, -1.0], Garment::Pants);
    expect("left_forearm", [0.0, 1.0, 0.0], Garment::Jacket);
    expect("right_hand", [0.0, -1.0, 0.0], Garment::Gloves);
    expect("left_shank", [0.0, 0.0, -1.0], Garment::Pants);
    expect("right_foot", [1.0, 0.0, 0.0], Garment::Shoes);
}

/// The rest pose's geometry, computed by hand from the file's numbers: the segments stack
/// from the vertex (1.75 m) down to the ankle, 0.07 m above the floor.
#[test]
fn rest_pose_stacks_to_a_one_point_seven_five_metre_adult() {
    let skeleton = Skeleton::default_15();
    let poses = rest_pose(&skeleton);
    let at = |name: &str| poses[skeleton.segment_index(name).unwrap()];
    let vertex = at("head").bone_end.z;
    let ankle = at("left_foot").origin.z;
    assert!((vertex - 0.32).abs() < 1e-12);
    // neck base 0 → lower back −0.38 → hips −0.50 → knees −0.93 → ankles −1.36.
    assert!((ankle + 1.36).abs() < 1e-12, "{ankle}");
    assert!((vertex - ankle + 0.07 - 1.75).abs() < 1e-12);
    assert_eq!(skeleton.nominal_height(), Some(1.75));
    // Fingertips: shoulder at y = 0.19, then 0.325 + 0.255 + 0.19.
    assert!((at("left_hand").bone_end.y - 0.96).abs() < 1e-12);
    assert!((at("right_hand").bone_end.y + 0.96).abs() < 1e-12);
    assert!((at("left_upper_arm").origin.z + 0.03).abs() < 1e-12);
    assert!((at("right_thigh").origin - nalgebra::Point3::new(0.0, -0.09, -0.50)).norm() < 1e-12);
    assert!((at("left_foot").bone_end.x - 0.26).abs() < 1e-12);
}

/// Each shipped IMU board has its z axis along the outward surface normal and (but for the
/// hat's IMU 0) its x axis along the bone; the hat's IMU 0 looks forward with z up; each IR
/// sensor looks at the skin, opposite the outward normal where it sits.
#[test]
fn shipped_sensor_mounts_are_on_the_surface_facing_out() {
    for (skeleton, _, _) in shipped() {
        for imu in skeleton.imu_slots() {
            let segment = &skeleton.segments()[imu.segment];
            let label = format!(
                "{} {} imu {}",
                skeleton.name(),
                segment.name(),
                imu.index_in_segment
            );
            let q = imu.slot.q_segment_sensor;
            let (x, z) = (q * Vector3::x(), q * Vector3::z());
            if imu.segment == 0 && imu.index_in_segment == 0 {
                assert!(
                    (x - Vector3::x()).norm() < 1e-6,
                    "{label}: hat IMU x forward"
                );
                assert!((z - Vector3::z()).norm() < 1e-6, "{label}: hat IMU z up");
                continue;
            }
            let bone = segment.bone_direction().into_inner();
            assert!((x - bone).norm() < 1e-6, "{label}: x along the bone");
            let p = imu.slot.position;
            if segment.garment() == Garment::Shoes {
                // The foot's bone runs forward at ankle height, above the instep: the shoe's
                // IMU 0 sits on the instep facing up, IMU 1 on the outer side facing out.
                let outward = [Vector3::z(), Vector3::y() * p.y.signum()][imu.index_in_segment];
                assert!((z - outward).norm() < 1e-6, "{label}: shoe normal");
                continue;
            }
            let radial = p - bone * bone.dot(&p);
            assert!(
                radial.norm() > 0.015,
                "{label}: off the bone axis, on the surface"
            );
            assert!(
                (z - radial.normalize()).norm() < 1e-6,
                "{label}: z along the normal"
            );
            let along = bone.dot(&p);
            assert!(
                along > 0.0 && along < segment.length(),
                "{label}: within the bone"
            );
        }
        for segment in skeleton.segments() {
            let ir = segment.ir().expect("one IR per shipped segment");
            let bone = segment.bone_direction().into_inner();
            let radial = ir.position - bone * bone.dot(&ir.position);
            let outward = match segment.garment() {
                Garment::Hat => Vector3::x(),
                Garment::Shoes => Vector3::z(),
                _ => radial.normalize(),
            };
            assert!(
                (ir.direction.into_inner() + outward).norm() < 1e-6,
                "{} IR looks at the skin",
                segment.name()
            );
        }
    }
}

#[test]
fn second_imu_sits_further_along_each_limb() {
    let skeleton = Skeleton::default_13_2imu();
    // Head, chest and pelvis carry their second IMU on the other face instead.
    for segment in skeleton.segments().iter().skip(3) {
        let bone = segment.bone_direction().into_inner();
        let [first, second] = segment.imus() else {
            panic!("two IMUs")
        };
        assert!(
            bone.dot(&second.position) > bone.dot(&first.position),
            "{}",
            segment.name()
        );
        assert!(
            (second.position - first.position).norm() > 0.05,
            "{}",
            segment.name()
        );
    }
    assert_eq!(skeleton.imu_index(3, 1), Some(7));
    assert_eq!(skeleton.imu_segment(7), Some(3));
    assert_eq!(skeleton.imu_range(12), 24..26);
    assert_eq!(skeleton.imu_segment(26), None);
}

#[test]
fn toml_round_trip_gives_the_same_skeleton() {
    for (skeleton, _, _) in shipped() {
        let text = skeleton.to_toml_string();
        let back = Skeleton::from_toml_str(&text).unwrap();
        assert_eq!(back.to_toml_string(), text);
        assert_eq!(back.segment_count(), skeleton.segment_count());
        for (a, b) in back.imu_slots().zip(skeleton.imu_slots()) {
            assert!(a.slot.q_segment_sensor.angle_to(&b.slot.q_segment_sensor) < 1e-15);
            assert_eq!(a.slot.position, b.slot.position);
        }
    }
}

#[test]
fn scaling_moves_attach_points_and_sensors_with_their_segment() {
    let skeleton = Skeleton::default_13();
    let arm = skeleton.segment_index("left_upper_arm").unwrap();
    let scaled = skeleton
        .scaled_by(|segment| {
            if segment.name() == "left_upper_arm" {
                1.2
            } else {
                0.9
            }
        })
        .unwrap()
        .with_nominal_height(1.6)
        .unwrap();
    let original = &skeleton.segments()[arm];
    let segment = &scaled.segments()[arm];
    assert!((segment.length() - 0.325 * 1.2).abs() < 1e-12);
    // The shoulder sits in the chest's frame: it scales with the chest.
    assert!((segment.attach() - original.attach() * 0.9).norm() < 1e-12);
    assert!((segment.imus()[0].position - original.imus()[0].position * 1.2).norm() < 1e-12);
    // The elbow (default attach) stays at the scaled bone end.
    let forearm = &scaled.segments()[arm + 1];
    assert!((forearm.attach() - segment.bone_end()).norm() < 1e-12);
    assert_eq!(scaled.nominal_height(), Some(1.6));
    assert!(matches!(
        skeleton.scaled_by(|_| 0.0),
        Err(SkeletonError::BadValue { .. })
    ));
}

/// A two-segment file to break in one place at a time.
fn file(segments: &str, sensors: &str) -> String {
    format!("name = \"test\"\n{segments}\n{sensors}")
}

const HEAD: &str = r#"
[[segment]]
name = "head"
garment = "hat"
bone_direction = [0.0, 0.0, 1.0]
length = 0.3
"#;

fn segment(name: &str, parent: &str, joint: &str) -> String {
    format!(
        "[[segment]]\nname = \"{name}\"\nparent = \"{parent}\"\njoint = \"{joint}\"\n\
         garment = \"jacket\"\nbone_direction = [0.0, 0.0, -1.0]\nlength = 0.4\n"
    )
}

const IMU_ON_HEAD: &str =
    "[[imu]]\nsegment = \"head\"\nposition = [0.0, 0.0, 0.3]\nrotation = [1.0, 0.0, 0.0, 0.0]\n";

/// Whether an error is the one a broken file should give.
type ErrorCheck = fn(&SkeletonError) -> bool;

fn error(text: &str) -> SkeletonError {
    Skeleton::from_toml_str(text).expect_err("the file is invalid")
}

#[test]
fn a_minimal_valid_file_loads() {
    let skeleton = Skeleton::from_toml_str(&file(
        &format!("{HEAD}{}", segment("chest", "head", "neck")),
        IMU_ON_HEAD,
    ))
    .unwrap();
    assert_eq!(skeleton.segment_count(), 2);
    assert_eq!(skeleton.imu_count(), 1);
    // Default attach: the head's bone end.
    assert!((skeleton.segments()[1].attach() - Vector3::new(0.0, 0.0, 0.3)).norm() < 1e-12);
}

#[test]
fn validation_names_the_first_problem() {
    let chest = segment("chest", "head", "neck");
    let cases: Vec<(String, ErrorCheck, &str)> = vec![
        (
            file(
                &format!(
                    "{HEAD}{}{}",
                    segment("a", "b", "j1"),
                    segment("b", "a", "j2")
                ),
                "",
            ),
            |e| matches!(e, SkeletonError::Cycle { cycle } if cycle == &["a", "b", "a"]),
            "cycle",
        ),
        (
            file(&format!("{HEAD}{}", segment("chest", "torso", "neck")), ""),
            |e| matches!(e, SkeletonError::UnknownParent { segment, parent } if segment == "chest" && parent == "torso"),
            "unknown parent",
        ),
        (
            file(&format!("{HEAD}{}", HEAD.replace("head", "hat_two")), ""),
            |e| matches!(e, SkeletonError::TwoRoots { first, second } if first == "head" && second == "hat_two"),
            "two roots",
        ),
        (
            file(&format!("{HEAD}{chest}{chest}"), ""),
            |e| matches!(e, SkeletonError::DuplicateSegment { name, first: 1, second: 2 } if name == "chest"),
            "duplicate segment",
        ),
        (
            file(
                &format!("{HEAD}{chest}"),
                &IMU_ON_HEAD.replace("\"head\"", "\"tail\""),
            ),
            |e| matches!(e, SkeletonError::SensorOnNoSegment { kind: "imu", entry: 0, segment } if segment == "tail"),
            "sensor on no segment",
        ),
        (
            file(&format!("{chest}{HEAD}"), ""),
            |e| matches!(e, SkeletonError::RootNotFirst { root } if root == "head"),
            "root not first",
        ),
        (
            file(
                &format!("{HEAD}{}{}", chest, segment("pelvis", "chest", "neck")),
                "",
            ),
            |e| matches!(e, SkeletonError::DuplicateJoint { name, .. } if name == "neck"),
            "duplicate joint",
        ),
        (
            file(
                &format!("{HEAD}{}", chest.replace("length = 0.4", "length = -0.4")),
                "",
            ),
            |e| matches!(e, SkeletonError::BadValue { segment, field, .. } if segment == "chest" && field == "length"),
            "negative length",
        ),
        (
            file(
                &format!(
                    "{HEAD}{}",
                    chest.replace("[0.0, 0.0, -1.0]", "[0.0, 0.5, -1.0]")
                ),
                "",
            ),
            |e| matches!(e, SkeletonError::BadValue { field, .. } if field == "bone_direction"),
            "bone not unit",
        ),
        (
            file(
                &format!("{HEAD}{chest}"),
                &IMU_ON_HEAD.replace("[1.0, 0.0, 0.0, 0.0]", "[1.0, 0.2, 0.0, 0.0]"),
            ),
            |e| matches!(e, SkeletonError::BadValue { field, .. } if field == "imu[0].rotation"),
            "rotation not unit",
        ),
        (
            file(
                &format!("{HEAD}{chest}").replace("garment = \"jacket\"", "garment = \"scarf\""),
                "",
            ),
            |e| matches!(e, SkeletonError::Syntax { message } if message.contains("scarf")),
            "unknown garment",
        ),
        (
            file(
                &format!("{HEAD}{chest}").replace("length = 0.4", "lenght = 0.4"),
                "",
            ),
            |e| matches!(e, SkeletonError::Syntax { message } if message.contains("lenght")),
            "misspelt field",
        ),
        (
            file("", ""),
            |e| matches!(e, SkeletonError::Empty),
            "no segments",
        ),
        (
            file(
                &format!("{HEAD}{}", chest.replace("joint = \"neck\"\n", "")),
                "",
            ),
            |e| matches!(e, SkeletonError::JointName { segment, .. } if segment == "chest"),
            "missing joint name",
        ),
    ];
    for (text, expected, what) in cases {
        let e = error(&text);
        assert!(expected(&e), "{what}: got {e}");
        // One line naming the problem; a syntax error also says where (the parser quotes
        // the offending line below its message).
        match &e {
            SkeletonError::Syntax { message } => assert!(message.contains("line"), "{message}"),
            _ => assert!(!e.to_string().contains('\n'), "{what}: {e}"),
        }
    }
}

#[test]
fn a_missing_file_is_an_io_error_naming_the_path() {
    let e = Skeleton::from_path("/nonexistent/body.toml").unwrap_err();
    assert!(matches!(e, SkeletonError::Io { .. }));
    assert!(e.to_string().contains("/nonexistent/body.toml"));
}

#[test]
fn shipped_files_load_from_their_path() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/skeletons/default_13_2imu.toml"
    );
    assert_eq!(
        Skeleton::from_path(path).unwrap(),
        Skeleton::default_13_2imu()
    );
}
