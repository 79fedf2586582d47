//! The feature spec: layout, validation, narrowing, and frame assembly by channel name.

use mocap_infer::{
    ContextWindow, FeatureError, FeatureParams, FeatureSpec, ImuReading, OrientationFeature,
    OutputKind, SkeletonLayout, SpecError,
};
use nalgebra::{UnitQuaternion, Vector3};

fn full_params() -> FeatureParams {
    FeatureParams {
        imus_per_segment: 2,
        ir: true,
        orientation: OrientationFeature::RelativeToRoot,
        ..FeatureParams::default()
    }
}

fn spec(params: FeatureParams) -> FeatureSpec {
    FeatureSpec::new(SkeletonLayout::default_13(), params).unwrap()
}

#[test]
fn the_paper_layout_has_1001_inputs_and_named_outputs() {
    let spec = FeatureSpec::paper_default();
    assert_eq!(spec.channels_per_frame(), 143);
    assert_eq!(spec.input_len(), 1001);
    let first: Vec<&str> = spec.channels()[..11].iter().map(String::as_str).collect();
    assert_eq!(
        first,
        [
            "head.imu0.acc.x",
            "head.imu0.acc.y",
            "head.imu0.acc.z",
            "head.imu0.gyr.x",
            "head.imu0.gyr.y",
            "head.imu0.gyr.z",
            "head.imu0.mag.x",
            "head.imu0.mag.y",
            "head.imu0.mag.z",
            "head.imu0.temp",
            "head.ir"
        ]
    );
    assert_eq!(spec.channels()[4 * 11], "left_forearm.imu0.acc.x");
    assert_eq!(spec.outputs(OutputKind::Displacement).len(), 39);
    assert_eq!(
        spec.outputs(OutputKind::Displacement)[0],
        "head.imu0.disp.z"
    );
    assert_eq!(spec.outputs(OutputKind::Joints).len(), 36);
    assert_eq!(
        spec.outputs(OutputKind::Joints)[9..12],
        ["left_elbow.z", "left_elbow.y", "left_elbow.x"]
    );
}

#[test]
fn two_imus_with_orientation_are_segment_major() {
    let spec = spec(full_params());
    assert_eq!(spec.channels_per_imu(), 14);
    assert_eq!(spec.channels_per_frame(), 13 * (2 * 14 + 1));
    assert_eq!(spec.channels()[14], "head.imu1.acc.x");
    assert_eq!(spec.channels()[28], "head.ir");
    assert_eq!(spec.channels()[29], "chest.imu0.acc.x");
    assert_eq!(spec.outputs(OutputKind::Displacement).len(), 13 * 2 * 3);
}

#[test]
fn json_round_trips_and_the_hash_is_of_the_canonical_bytes() {
    let original = spec(full_params());
    let parsed = FeatureSpec::from_json(original.to_json()).unwrap();
    assert_eq!(parsed, original);
    // Whitespace and key order do not change what is parsed, nor the hash.
    let value: serde_json::Value = serde_json::from_str(original.to_json()).unwrap();
    let pretty = serde_json::to_string_pretty(&value).unwrap();
    assert_eq!(
        FeatureSpec::from_json(&pretty).unwrap().hash(),
        original.hash()
    );
    assert_eq!(original.hash().len(), 64);
    assert_ne!(original.hash(), FeatureSpec::paper_default().hash());
}

#[test]
fn a_spec_whose_lists_disagree_with_its_parameters_is_refused() {
    let spec = FeatureSpec::paper_default();
    let mut value: serde_json::Value = serde_json::from_str(spec.to_json()).unwrap();
    value["channels"].as_array_mut().unwrap().swap(0, 1);
    let error = FeatureSpec::from_json(&value.to_string()).unwrap_err();
    assert_eq!(
        error,
        SpecError::Inconsistent {
            list: "channels",
            index: 0,
            found: Some("head.imu0.acc.y".into()),
            expected: Some("head.imu0.acc.x".into()),
        }
    );
    value["version"] = 2.into();
    assert_eq!(
        FeatureSpec::from_json(&value.to_string()).unwrap_err(),
        SpecError::UnsupportedVersion {
            found: 2,
            supported: 1
        }
    );
    assert!(matches!(
        FeatureSpec::from_json("{\"version\": 1}"),
        Err(SpecError::Json(_))
    ));
}

#[test]
fn invalid_parameters_and_skeletons_are_typed_errors() {
    let bad = |params| FeatureSpec::new(SkeletonLayout::default_13(), params).unwrap_err();
    let base = FeatureParams::default();
    assert_eq!(
        bad(FeatureParams {
            imus_per_segment: 3,
            ..base
        }),
        SpecError::ImusPerSegment(3)
    );
    assert_eq!(
        bad(FeatureParams { window: 0, ..base }),
        SpecError::EmptyWindow(0)
    );
    assert!(matches!(
        SkeletonLayout::new("tiny", &["a", "b"], &["j", "k"]),
        Err(SpecError::JointCount {
            segments: 2,
            joints: 2,
            ..
        })
    ));
    assert!(matches!(
        SkeletonLayout::new("tiny", &["a", "B"], &["j"]),
        Err(SpecError::Name { .. })
    ));
    assert!(matches!(
        SkeletonLayout::new("tiny", &["a", "j"], &["j"]),
        Err(SpecError::Name { .. })
    ));
}

#[test]
fn selecting_fewer_inputs_equals_building_them_and_indexes_the_parent_by_name() {
    let parent = spec(full_params());
    let params = FeatureParams {
        imus_per_segment: 1,
        ir: false,
        orientation: OrientationFeature::None,
        window: 3,
        ..FeatureParams::default()
    };
    let narrowed = parent.select(params).unwrap();
    assert_eq!(narrowed, spec(params));
    let indices = narrowed.channel_indices_in(&parent).unwrap();
    for (name, index) in narrowed.channels().iter().zip(&indices) {
        assert_eq!(&parent.channels()[*index], name);
    }
    assert_eq!(indices[10], 29); // chest.imu0.acc.x, past the head's second IMU and IR
    let refused = FeatureSpec::paper_default()
        .select(full_params())
        .unwrap_err();
    assert!(matches!(refused, SpecError::NotASubset { .. }), "{refused}");
}

#[test]
fn a_frame_is_written_in_channel_order_with_the_relative_orientation() {
    let spec = spec(full_params());
    let q_earth_head = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 2.0);
    let q_head_sensor = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.5);
    let mut imus = vec![
        ImuReading {
            q_earth_sensor: q_earth_head,
            ..ImuReading::default()
        };
        spec.imu_count()
    ];
    // chest.imu1 (IMU 3): distinctive readings and an orientation whose stored
    // quaternion has w < 0, which the feature must flip.
    imus[3] = ImuReading {
        acc_mps2: Vector3::new(1.0, 2.0, 3.0),
        gyr_radps: Vector3::new(4.0, 5.0, 6.0),
        mag_ut: Vector3::new(7.0, 8.0, 9.0),
        temp_c: 31.5,
        q_earth_sensor: UnitQuaternion::new_unchecked(-(q_earth_head * q_head_sensor).into_inner()),
    };
    let mut ir = vec![Some(4.0); 13];
    ir[1] = None;
    let mut frame = vec![f32::NAN; spec.channels_per_frame()];
    spec.write_frame(&imus, &ir, &mut frame).unwrap();

    let at = |name: &str| frame[spec.channels().iter().position(|c| c == name).unwrap()];
    let raw = [
        "acc.x", "acc.y", "acc.z", "gyr.x", "gyr.y", "gyr.z", "mag.x", "mag.y", "mag.z", "temp",
    ];
    for (i, channel) in raw.iter().enumerate() {
        assert_eq!(
            at(&format!("chest.imu1.{channel}")),
            [1., 2., 3., 4., 5., 6., 7., 8., 9., 31.5][i]
        );
    }
    let (half_sin, half_cos) = (0.25f64.sin() as f32, 0.25f64.cos() as f32);
    assert!((at("chest.imu1.orient.w") - half_cos).abs() < 1e-6);
    assert!((at("chest.imu1.orient.x") - half_sin).abs() < 1e-6);
    assert_eq!(at("chest.imu1.orient.y").abs(), 0.0);
    assert_eq!(at("head.imu0.orient.w"), 1.0); // the root relative to itself
    assert_eq!(at("chest.ir"), spec.params().ir_fill_mm as f32);
    assert_eq!(at("pelvis.ir"), 4.0);
    assert!(frame.iter().all(|v| v.is_finite()));
}

#[test]
fn bad_readings_are_refused_by_name_and_leave_the_window_untouched() {
    let spec = FeatureSpec::paper_default();
    let mut imus = vec![ImuReading::default(); 13];
    imus[5].gyr_radps.y = f64::NAN;
    let mut window = ContextWindow::for_spec(&spec);
    let error = window.push_readings(&spec, &imus, &[None; 13]).unwrap_err();
    assert!(
        matches!(&error, FeatureError::NotFinite { channel, .. } if channel == "left_hand.imu0.gyr.y"),
        "{error}"
    );
    assert_eq!(window.input(), None);
    let error = window
        .push_readings(&spec, &imus[..12], &[None; 13])
        .unwrap_err();
    assert_eq!(
        error,
        FeatureError::Length {
            what: "imus",
            found: 12,
            expected: 13
        }
    );
}
