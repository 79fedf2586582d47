//! The mapping file: the built-in CMU mapping, and one typed error per malformed mapping or
//! per mapping that does not fit the skeleton it is applied to.

use mocap_bvh::{
    BoneSpec, Bvh, CMU_MAPPING_TOML, MappingError, RetargetError, RetargetSettings, RigMapping,
    Segment, TwistAxis, retarget,
};

#[test]
fn the_built_in_cmu_mapping_maps_all_fifteen_segments() {
    let mapping = RigMapping::cmu();
    assert_eq!(mapping.unit_m(), 0.01);
    assert_eq!(mapping.up().into_inner(), nalgebra::Vector3::y());
    let segments: Vec<_> = mapping
        .segments()
        .iter()
        .map(|mapped| mapped.segment)
        .collect();
    assert_eq!(segments, Segment::ALL);
    let left_shank = &mapping.segments()[Segment::LeftShank.index()];
    assert_eq!(left_shank.joint, "CC_Base_L_Calf");
    assert_eq!(left_shank.bone, BoneSpec::Toward("CC_Base_L_Foot".into()));
    assert_eq!(left_shank.twist_axis, TwistAxis::Forward);
    assert_eq!(
        mapping.segments()[Segment::LeftFoot.index()].twist_axis,
        TwistAxis::Left
    );
}

/// The CMU mapping with one line replaced (the line must exist).
fn edited(from: &str, to: &str) -> String {
    assert!(
        CMU_MAPPING_TOML.contains(from),
        "{from:?} not in the mapping"
    );
    CMU_MAPPING_TOML.replacen(from, to, 1)
}

/// The CMU mapping without one segment's table.
fn without_segment(name: &str) -> String {
    let start = CMU_MAPPING_TOML
        .find(&format!("[segments.{name}]"))
        .unwrap();
    let end = start + CMU_MAPPING_TOML[start..].find("\n\n").unwrap() + 2;
    format!("{}{}", &CMU_MAPPING_TOML[..start], &CMU_MAPPING_TOML[end..])
}

/// Recognises the error a case expects.
type Expected = fn(&MappingError) -> bool;

#[test]
fn malformed_mappings_give_typed_errors() {
    use MappingError::*;
    #[rustfmt::skip]
    let cases: Vec<(&str, String, Expected)> = vec![
        ("not TOML", "unit_m = = 1".into(), |error| matches!(error, Toml { .. })),
        ("unknown key", edited("unit_m = 0.01", "unit_m = 0.01\nscale = 2"), |error| matches!(error, Toml { message } if message.contains("scale"))),
        ("missing unit", edited("unit_m = 0.01\n", ""), |error| matches!(error, Toml { message } if message.contains("unit_m"))),
        ("zero unit", edited("unit_m = 0.01", "unit_m = 0.0"), |error| matches!(error, InvalidUnit { .. })),
        ("NaN unit", edited("unit_m = 0.01", "unit_m = nan"), |error| matches!(error, InvalidUnit { .. })),
        ("bad up axis", edited("up = \"+y\"", "up = \"+w\""), |error| matches!(error, InvalidAxis { axis, .. } if axis == "+w")),
        ("zero up vector", edited("up = \"+y\"", "up = [0.0, 0.0, 0.0]"), |error| matches!(error, DegenerateVector { .. })),
        ("unknown segment", edited("[segments.head]", "[segments.tail]"), |error| matches!(error, UnknownSegment { name } if name == "tail")),
        ("missing segment", without_segment("left_hand"), |error| matches!(error, MissingSegment { segment: "left_hand" })),
        ("two twist references", edited("bone = \"+y\"\nforward = \"+z\"", "bone = \"+y\"\nforward = \"+z\"\nup = \"+y\""), |error| matches!(error, TwistReference { segment: "head" })),
        ("no twist reference", edited("bone = \"+y\"\nforward = \"+z\"", "bone = \"+y\""), |error| matches!(error, TwistReference { segment: "head" })),
        ("forward on a foot", edited("left = \"-x\"", "forward = \"+z\""), |error| matches!(error, TwistAlongBone { segment: "left_foot", reference: "forward" })),
        ("twist along the bone axis", edited("bone = \"+y\"\nforward = \"+z\"", "bone = \"+y\"\nforward = [0.1, 1.0, 0.2]"), |error| matches!(error, TwistNearlyParallel { segment: "head", .. })),
        ("bad bone axis", edited("bone = \"+y\"", "bone = \"y+\""), |error| matches!(error, InvalidAxis { segment, .. } if segment == "head")),
    ];
    for (name, text, expected) in cases {
        let error = RigMapping::from_toml(&text).expect_err(name);
        assert!(expected(&error), "{name}: unexpected error {error}");
    }
}

#[test]
fn bare_axis_letters_are_positive() {
    let text = edited(
        "bone = \"+y\"\nforward = \"+z\"",
        "bone = \"y\"\nforward = \"Z\"",
    );
    let mapping = RigMapping::from_toml(&text).unwrap();
    let head = &mapping.segments()[Segment::Head.index()];
    assert_eq!(head.twist_local.into_inner(), nalgebra::Vector3::z());
}

fn excerpt() -> Bvh {
    let path = mocap_testdata::fixture("cmu/002_01_walk_excerpt.bvh");
    Bvh::parse(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn apply(text: &str) -> Result<mocap_bvh::RetargetedClip, RetargetError> {
    retarget(
        &excerpt(),
        &RigMapping::from_toml(text).unwrap(),
        &RetargetSettings::default(),
    )
}

#[test]
fn a_mapping_that_does_not_fit_the_skeleton_is_refused() {
    use MappingError::*;
    let unknown = apply(&edited("joint = \"CC_Base_Head\"", "joint = \"Head\""));
    assert!(
        matches!(&unknown, Err(RetargetError::Mapping(UnknownJoint { segment: "head", joint })) if joint == "Head"),
        "{unknown:?}"
    );
    // The hand is not a direct child of the upper arm.
    let not_child = apply(&edited(
        "toward = \"CC_Base_L_Forearm\"",
        "toward = \"CC_Base_L_Hand\"",
    ));
    assert!(
        matches!(
            &not_child,
            Err(RetargetError::Mapping(NotRigidChild {
                segment: "left_upper_arm",
                ..
            }))
        ),
        "{not_child:?}"
    );
    // The forearm's child runs along its local y, and so does this twist reference.
    let parallel = apply(&edited(
        "bone = { toward = \"CC_Base_L_Hand\" }\nforward = [-0.5, 0.0, 0.866025]",
        "bone = { toward = \"CC_Base_L_Hand\" }\nforward = \"-y\"",
    ));
    assert!(
        matches!(
            &parallel,
            Err(RetargetError::Mapping(TwistNearlyParallel {
                segment: "left_forearm",
                ..
            }))
        ),
        "{parallel:?}"
    );
    // A child that a position channel moves has no fixed offset to take the bone from.
    let text =
        std::fs::read_to_string(mocap_testdata::fixture("cmu/002_01_walk_excerpt.bvh")).unwrap();
    let forearm = text.find("JOINT CC_Base_L_Forearm").unwrap();
    let channels = forearm + text[forearm..].find("CHANNELS 3 Zrotation").unwrap();
    let moved = format!(
        "{}CHANNELS 3 Xposition{}",
        &text[..channels],
        &text[channels + "CHANNELS 3 Zrotation".len()..]
    );
    let bvh = Bvh::parse(&moved).unwrap();
    let result = retarget(&bvh, &RigMapping::cmu(), &RetargetSettings::default());
    assert!(
        matches!(&result, Err(RetargetError::Mapping(NotRigidChild { segment: "left_upper_arm", child, .. })) if child == "CC_Base_L_Forearm"),
        "{result:?}"
    );
}

#[test]
fn an_empty_clip_or_a_bad_speed_limit_is_refused() {
    let text =
        std::fs::read_to_string(mocap_testdata::fixture("cmu/002_01_walk_excerpt.bvh")).unwrap();
    let header_end = text.find("Frames: 60").unwrap();
    let empty = format!("{}Frames: 0\nFrame Time: 0.016667\n", &text[..header_end]);
    let bvh = Bvh::parse(&empty).unwrap();
    let result = retarget(&bvh, &RigMapping::cmu(), &RetargetSettings::default());
    assert_eq!(result.unwrap_err(), RetargetError::NoFrames);
    let negative = RetargetSettings {
        max_pelvis_speed_m_s: -1.0,
        ..RetargetSettings::default()
    };
    let result = retarget(&excerpt(), &RigMapping::cmu(), &negative);
    assert!(matches!(
        result,
        Err(RetargetError::InvalidSpeedLimit { .. })
    ));
}
