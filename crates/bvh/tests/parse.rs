//! The BVH reader: structure of a small hand-written file, the dialect variants seen in the
//! wild, one typed error (with the right line) per defect, and no panic on mutated input.

use mocap_bvh::{Bvh, Channel, ParseErrorKind};
use nalgebra::Vector3;
use proptest::prelude::*;

/// Line numbers matter in the error tests below: keep this layout.
const SMALL: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Spine
  {
    OFFSET 0 10.5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 20 0
    }
  }
  JOINT Leg
  {
    OFFSET -8 -2 0.25
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT Foot
    {
      OFFSET 0 -40 0
      CHANNELS 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 10 20 30 40 50 60 70 80 90
-1 -2 -3 0 0 0 0 0 0 0 0 0
";

#[test]
fn reads_the_hierarchy_and_motion() {
    let bvh = Bvh::parse(SMALL).unwrap();
    let names: Vec<_> = bvh.joints().iter().map(|joint| joint.name()).collect();
    assert_eq!(names, ["Hips", "Spine", "Leg", "Foot"]);
    let parents: Vec<_> = bvh.joints().iter().map(|joint| joint.parent()).collect();
    assert_eq!(parents, [None, Some(0), Some(0), Some(2)]);
    assert_eq!(bvh.joints()[2].offset(), Vector3::new(-8.0, -2.0, 0.25));
    assert_eq!(
        bvh.joints()[1].end_site(),
        Some(Vector3::new(0.0, 20.0, 0.0))
    );
    assert_eq!(bvh.joints()[3].end_site(), None);
    assert_eq!(
        bvh.joints()[1].channels(),
        [Channel::RotationZ, Channel::RotationX, Channel::RotationY]
    );
    assert!(bvh.joints()[3].channels().is_empty());
    let first_channels: Vec<_> = bvh
        .joints()
        .iter()
        .map(|joint| joint.first_channel())
        .collect();
    assert_eq!(first_channels, [0, 6, 9, 12]);
    assert_eq!(bvh.channel_count(), 12);
    assert_eq!(bvh.frame_count(), 2);
    assert_eq!(bvh.frame_time_s(), 0.0333333);
    assert_eq!(bvh.frame(0).unwrap()[11], 90.0);
    assert_eq!(bvh.frame(1).unwrap()[..3], [-1.0, -2.0, -3.0]);
    assert!(bvh.frame(2).is_none());
    assert_eq!(bvh.children(0).collect::<Vec<_>>(), [1, 2]);
    assert_eq!(bvh.joint_index("Foot"), Some(3));
    assert_eq!(bvh.joint_index("foot"), None);
}

#[test]
fn accepts_dialect_variants() {
    // CRLF line ends, tabs, lower-case keywords and channels, `Frames:` glued to its count,
    // a detached colon, a joint without a CHANNELS line, braces on the header line.
    let text = "HIERARCHY\r\nroot Hips {\r\n\tOFFSET 0 0 0\r\n\tCHANNELS 3 xrotation yrotation zrotation\r\n\
                JOINT A {\r\nOFFSET 1 0 0\r\n}\r\n}\r\nMOTION\r\nFrames:3\r\nFrame Time : 0.01\r\n\
                1 2 3\r\n\r\n4 5 6\r\n7 8 9\r\n";
    let bvh = Bvh::parse(text).unwrap();
    assert_eq!(bvh.joints().len(), 2);
    assert!(bvh.joints()[1].channels().is_empty());
    assert_eq!(bvh.frame_count(), 3);
    assert_eq!(bvh.frame(2).unwrap(), [7.0, 8.0, 9.0]);
    assert_eq!(bvh.frame_time_s(), 0.01);
}

/// Replaces the first occurrence of `from` in SMALL (which must exist).
fn mutate(from: &str, to: &str) -> String {
    assert!(SMALL.contains(from), "{from:?} not in the sample");
    SMALL.replacen(from, to, 1)
}

/// Recognises the error kind a case expects.
type Expected = fn(&ParseErrorKind) -> bool;

#[test]
fn each_defect_gives_one_typed_error_at_its_line() {
    use ParseErrorKind::*;
    #[rustfmt::skip]
    let cases: Vec<(&str, String, usize, Expected)> = vec![
        ("empty file", String::new(), 1, |kind| matches!(kind, UnexpectedEnd { .. })),
        ("no HIERARCHY", mutate("HIERARCHY\n", ""), 1, |kind| matches!(kind, Unexpected { expected: "HIERARCHY", .. })),
        ("JOINT without a name", mutate("JOINT Spine\n  {", "JOINT\n  {"), 7, |kind| matches!(kind, Unexpected { expected: "a joint name", .. })),
        ("bad offset", mutate("OFFSET 0 10.5 0", "OFFSET 0 ten 0"), 8, |kind| matches!(kind, InvalidNumber { token, .. } if token == "ten")),
        ("NaN offset", mutate("OFFSET 0 10.5 0", "OFFSET 0 NaN 0"), 8, |kind| matches!(kind, NonFinite { .. })),
        ("short offset", mutate("OFFSET 0 10.5 0", "OFFSET 0 10.5"), 9, |kind| matches!(kind, InvalidNumber { token, .. } if token == "CHANNELS")),
        ("unknown channel", mutate("Zrotation Xrotation Yrotation", "Zrotation Wrotation Yrotation"), 9, |kind| matches!(kind, UnknownChannel { token } if token == "Wrotation")),
        ("too few channel names", mutate("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 4 Zrotation Xrotation Yrotation"), 10, |kind| matches!(kind, UnknownChannel { token } if token == "End")),
        ("too many channel names", mutate("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 2 Zrotation Xrotation Yrotation"), 9, |kind| matches!(kind, ChannelCountMismatch { declared: 2 })),
        ("seven channels", mutate("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 7 Zrotation Xrotation Yrotation"), 9, |kind| matches!(kind, TooManyChannels { declared: 7 })),
        ("negative channel count", mutate("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS -3 Zrotation Xrotation Yrotation"), 9, |kind| matches!(kind, InvalidNumber { .. })),
        ("repeated channel", mutate("Zrotation Xrotation Yrotation", "Zrotation Xrotation Zrotation"), 9, |kind| matches!(kind, DuplicateChannel { channel: "Zrotation", .. })),
        ("repeated joint name", mutate("JOINT Foot", "JOINT Spine"), 19, |kind| matches!(kind, DuplicateJointName { name } if name == "Spine")),
        ("misspelt End Site", mutate("End Site", "End Sit"), 10, |kind| matches!(kind, Unexpected { expected: "Site", .. })),
        ("stray keyword", mutate("JOINT Leg", "JOINTS Leg"), 15, |kind| matches!(kind, Unexpected { found, .. } if found == "JOINTS")),
        ("second ROOT", mutate("MOTION", "ROOT Other\nMOTION"), 26, |kind| matches!(kind, MultipleRoots { name } if name == "Other")),
        ("second HIERARCHY", mutate("MOTION", "HIERARCHY\nMOTION"), 26, |kind| matches!(kind, Unexpected { expected: "MOTION", .. })),
        ("extra closing brace", mutate("MOTION", "}\nMOTION"), 26, |kind| matches!(kind, Unexpected { expected: "MOTION", .. })),
        ("missing closing brace", mutate("}\nMOTION", "MOTION"), 25, |kind| matches!(kind, Unexpected { found, .. } if found == "MOTION")),
        ("no MOTION", SMALL[..SMALL.find("MOTION").unwrap()].to_owned(), 25, |kind| matches!(kind, UnexpectedEnd { expected: "MOTION" })),
        ("bad frame count", mutate("Frames: 2", "Frames: two"), 27, |kind| matches!(kind, InvalidNumber { what: "the frame count", .. })),
        ("zero frame time", mutate("Frame Time: 0.0333333", "Frame Time: 0"), 28, |kind| matches!(kind, NonPositiveFrameTime { .. })),
        ("junk after frame time", mutate("Frame Time: 0.0333333", "Frame Time: 0.0333333 s"), 28, |kind| matches!(kind, Unexpected { expected: "end of line", .. })),
        ("short frame", mutate("-1 -2 -3 0 0 0 0 0 0 0 0 0", "-1 -2 -3 0 0 0 0 0 0 0 0"), 30, |kind| matches!(kind, FrameValueCount { frame: 1, expected: 12, found: 11 })),
        ("long frame", mutate("-1 -2 -3 0 0 0 0 0 0 0 0 0", "-1 -2 -3 0 0 0 0 0 0 0 0 0 0"), 30, |kind| matches!(kind, FrameValueCount { frame: 1, found: 13, .. })),
        ("bad value", mutate("-1 -2 -3", "-1 -2e -3"), 30, |kind| matches!(kind, InvalidNumber { token, .. } if token == "-2e")),
        ("infinite value", mutate("-1 -2 -3", "-1 inf -3"), 30, |kind| matches!(kind, NonFinite { token, .. } if token == "inf")),
        ("missing frame", mutate("Frames: 2", "Frames: 3"), 30, |kind| matches!(kind, FrameCountMismatch { declared: 3, found: 2 })),
        ("extra frame", mutate("Frames: 2", "Frames: 1"), 30, |kind| matches!(kind, FrameCountMismatch { declared: 1, found: 2 })),
        ("truncated mid-frame", SMALL[..SMALL.len() - 8].to_owned(), 30, |kind| matches!(kind, FrameValueCount { frame: 1, .. })),
    ];
    for (name, text, line, expected) in cases {
        let error = Bvh::parse(&text).expect_err(name);
        assert!(expected(&error.kind), "{name}: unexpected error {error}");
        assert_eq!(error.line, line, "{name}: {error}");
        // The message names the line, for people.
        assert!(
            error.to_string().starts_with(&format!("BVH line {line}: ")),
            "{error}"
        );
    }
}

#[test]
fn a_huge_declared_frame_count_is_not_trusted() {
    let text = mutate("Frames: 2", "Frames: 18446744073709551615");
    let error = Bvh::parse(&text).unwrap_err();
    assert!(
        matches!(
            error.kind,
            ParseErrorKind::FrameCountMismatch { found: 2, .. }
        ),
        "{error}"
    );
}

#[test]
fn deep_nesting_does_not_overflow_the_stack() {
    let depth = 100_000;
    let mut text = String::from("HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\n");
    for index in 1..depth {
        text.push_str(&format!("JOINT J{index}\n{{\nOFFSET 0 1 0\n"));
    }
    text.push_str(&"}\n".repeat(depth));
    text.push_str("MOTION\nFrames: 0\nFrame Time: 0.01\n");
    let bvh = Bvh::parse(&text).unwrap();
    assert_eq!(bvh.joints().len(), depth);
    assert_eq!(bvh.joints()[depth - 1].parent(), Some(depth - 2));
}

/// One random edit of a valid file: delete, duplicate or replace a token, or cut the text.
#[derive(Debug, Clone)]
enum Edit {
    Delete(usize),
    Duplicate(usize),
    Replace(usize, String),
    Truncate(usize),
}

fn edit_strategy() -> impl Strategy<Value = Edit> {
    prop_oneof![
        any::<usize>().prop_map(Edit::Delete),
        any::<usize>().prop_map(Edit::Duplicate),
        (
            any::<usize>(),
            prop_oneof![
                Just("{".to_owned()),
                Just("}".to_owned()),
                Just("JOINT".to_owned()),
                Just("End".to_owned()),
                Just("ROOT".to_owned()),
                Just("MOTION".to_owned()),
                Just("CHANNELS".to_owned()),
                Just("-0".to_owned()),
                Just("1e400".to_owned()),
                "[ -~]{0,6}",
            ]
        )
            .prop_map(|(index, token)| Edit::Replace(index, token)),
        any::<usize>().prop_map(Edit::Truncate),
    ]
}

/// Applies edits token-wise, keeping the line structure.
fn apply(text: &str, edits: &[Edit]) -> String {
    let mut lines: Vec<Vec<String>> = text
        .lines()
        .map(|line| line.split_whitespace().map(str::to_owned).collect())
        .collect();
    for edit in edits {
        let positions: Vec<(usize, usize)> = lines
            .iter()
            .enumerate()
            .flat_map(|(line, tokens)| (0..tokens.len()).map(move |token| (line, token)))
            .collect();
        if positions.is_empty() {
            break;
        }
        match edit {
            Edit::Delete(index) => {
                let (line, token) = positions[index % positions.len()];
                lines[line].remove(token);
            }
            Edit::Duplicate(index) => {
                let (line, token) = positions[index % positions.len()];
                let copy = lines[line][token].clone();
                lines[line].insert(token, copy);
            }
            Edit::Replace(index, replacement) => {
                let (line, token) = positions[index % positions.len()];
                lines[line][token] = replacement.clone();
            }
            Edit::Truncate(index) => {
                let (line, token) = positions[index % positions.len()];
                lines.truncate(line + 1);
                lines[line].truncate(token);
            }
        }
    }
    lines
        .iter()
        .map(|tokens| tokens.join(" "))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The 101-joint CMU hierarchy with its first three frames.
fn cmu_head() -> String {
    let text =
        std::fs::read_to_string(mocap_testdata::fixture("cmu/002_01_walk_excerpt.bvh")).unwrap();
    let motion = text.find("Frames: 60").unwrap();
    let frames: Vec<&str> = text[motion..].lines().skip(2).take(3).collect();
    format!(
        "{}Frames: 3\nFrame Time: 0.016667\n{}\n",
        &text[..motion],
        frames.join("\n")
    )
}

#[test]
fn the_cmu_head_parses() {
    let bvh = Bvh::parse(&cmu_head()).unwrap();
    assert_eq!(
        (bvh.joints().len(), bvh.frame_count(), bvh.channel_count()),
        (101, 3, 306)
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    #[test]
    fn mutated_files_never_panic_and_errors_point_inside_the_file(
        edits in proptest::collection::vec(edit_strategy(), 1..4)
    ) {
        let text = apply(SMALL, &edits);
        match Bvh::parse(&text) {
            Ok(bvh) => prop_assert_eq!(bvh.frame_count() * bvh.channel_count(),
                (0..bvh.frame_count()).map(|frame| bvh.frame(frame).unwrap().len()).sum::<usize>()),
            Err(error) => prop_assert!(error.line >= 1 && error.line <= text.lines().count().max(1),
                "line {} of {}: {}", error.line, text.lines().count(), error),
        }
    }

    #[test]
    fn mutated_cmu_excerpts_never_panic(edits in proptest::collection::vec(edit_strategy(), 1..4)) {
        let text = apply(&cmu_head(), &edits);
        if let Err(error) = Bvh::parse(&text) {
            prop_assert!(error.line >= 1 && error.line <= text.lines().count().max(1));
        }
    }

    #[test]
    fn arbitrary_text_never_panics(text in "(?s).{0,400}") {
        let _ = Bvh::parse(&text);
    }
}
