//! Prints what a rig mapping makes of a BVH clip: length, rate, mapped segments and the range
//! of every joint angle in the project's Euler convention (intrinsic Z-Y'-X'', reported as
//! [z, y, x] in degrees, docs/conventions.md). Use it to check a new mapping on a walking
//! clip: knees flex about y only, and positively; left and right mirror (x and z flip sign).
//!
//! `cargo run -p mocap-bvh --example inspect -- FILE.bvh [MAPPING.toml] [--frame N]`
//! (default: the built-in CMU mapping). `--frame N` also prints every joint angle at frame N
//! of the file, with no frame dropped: on a T-pose frame they should all be near zero.

use std::process::ExitCode;

use mocap_bvh::{Bvh, RetargetSettings, RigMapping, Segment, retarget};
use nalgebra::{UnitQuaternion, Vector3};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("inspect: {message}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), String> {
    const USAGE: &str = "usage: inspect FILE.bvh [MAPPING.toml] [--frame N]";
    let mut positional = Vec::new();
    let mut show_frame = None;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        if arg == "--frame" {
            let value = args.next().ok_or(USAGE)?;
            show_frame = Some(value.parse::<usize>().map_err(|_| USAGE)?);
        } else {
            positional.push(arg);
        }
    }
    let mut positional = positional.into_iter();
    let bvh_path = positional.next().ok_or(USAGE)?;
    let mapping = match positional.next() {
        Some(path) => {
            let text =
                std::fs::read_to_string(&path).map_err(|error| format!("{path}: {error}"))?;
            RigMapping::from_toml(&text).map_err(|error| format!("{path}: {error}"))?
        }
        None => RigMapping::cmu(),
    };
    let text =
        std::fs::read_to_string(&bvh_path).map_err(|error| format!("{bvh_path}: {error}"))?;
    let bvh = Bvh::parse(&text).map_err(|error| format!("{bvh_path}: {error}"))?;
    let clip = retarget(&bvh, &mapping, &RetargetSettings::default())
        .map_err(|error| format!("{bvh_path}: {error}"))?;

    println!("{bvh_path}");
    println!(
        "  {} joints, {} channels; {} frames at {:.2} Hz = {:.2} s",
        bvh.joints().len(),
        bvh.channel_count(),
        clip.frame_count(),
        clip.frame_rate_hz(),
        clip.duration_s()
    );
    let pelvis_start = clip
        .joint_position_m(0, Segment::Pelvis)
        .unwrap_or_default();
    let pelvis_end = clip
        .joint_position_m(clip.frame_count() - 1, Segment::Pelvis)
        .unwrap_or_default();
    let travel = (pelvis_end - pelvis_start).xy();
    if clip.dropped_leading_frames() > 0 {
        println!(
            "  dropped the first {} frame(s): the pelvis jumps from there (a prepended pose)",
            clip.dropped_leading_frames()
        );
    }
    if let Some(fastest) = clip.fastest_rotation() {
        println!(
            "  fastest segment rotation: {} at frame {}, {:.0}°/s{}",
            fastest.segment,
            fastest.frame,
            fastest.speed_rad_s.to_degrees(),
            if fastest.speed_rad_s.to_degrees() > 2000.0 {
                " (faster than a human limb: a glitch in the file)"
            } else {
                ""
            }
        );
    }
    println!(
        "  pelvis travels {:.2} m ({:.2} m/s) toward {:.0}° (0° = where it faces at the start)",
        travel.norm(),
        travel.norm() / clip.duration_s().max(f64::EPSILON),
        travel.y.atan2(travel.x).to_degrees()
    );
    println!("  mapping: {}", mapping.name());
    for &segment in clip.segments() {
        println!(
            "    {:16} <- {}",
            segment.name(),
            clip.joint_name(segment).unwrap_or("?")
        );
    }

    println!("  joint angles [z, y, x] in degrees (min … max over the clip):");
    let per_frame: Vec<_> = clip
        .frames()
        .iter()
        .map(|frame| clip.joint_rotations(frame))
        .collect();
    for (joint, first) in per_frame[0].iter().enumerate() {
        let angles: Vec<[f64; 3]> = per_frame
            .iter()
            .map(|rotations| euler_zyx_deg(&rotations[joint].q_parent_child))
            .collect();
        let range = |axis: usize| {
            let values = angles.iter().map(|angle| angle[axis]);
            let low = values.clone().fold(f64::INFINITY, f64::min);
            let high = values.fold(f64::NEG_INFINITY, f64::max);
            format!("{low:7.1} … {high:6.1}")
        };
        println!(
            "    {:14} ({:>15} → {:15}) z {}  y {}  x {}",
            first.child.joint_name().unwrap_or("?"),
            first.parent.name(),
            first.child.name(),
            range(0),
            range(1),
            range(2)
        );
    }
    let up = |segment| {
        clip.frames()
            .iter()
            .filter_map(|frame| Some(frame.q_world_segment[clip.slot(segment)?] * Vector3::z()))
            .map(|z_axis| z_axis.z.clamp(-1.0, 1.0).acos().to_degrees())
            .fold(f64::INFINITY, f64::min)
    };
    println!(
        "  smallest tilt of the segment's z axis from vertical: head {:.1}°, pelvis {:.1}°, left foot {:.1}°, right foot {:.1}°",
        up(Segment::Head),
        up(Segment::Pelvis),
        up(Segment::LeftFoot),
        up(Segment::RightFoot)
    );
    if let Some(frame) = show_frame {
        let every_frame = RetargetSettings {
            max_pelvis_speed_m_s: f64::INFINITY,
            ..RetargetSettings::default()
        };
        let unclipped =
            retarget(&bvh, &mapping, &every_frame).map_err(|error| error.to_string())?;
        let shown = unclipped
            .frames()
            .get(frame)
            .ok_or_else(|| format!("the file has {} frames", unclipped.frame_count()))?;
        println!("  joint angles [z, y, x] in degrees at frame {frame} of the file:");
        for joint in unclipped.joint_rotations(shown) {
            let [z, y, x] = euler_zyx_deg(&joint.q_parent_child);
            let name = joint.child.joint_name().unwrap_or("?");
            println!("    {name:14} z {z:7.1}  y {y:7.1}  x {x:7.1}");
        }
    }
    Ok(())
}

/// [z, y, x] degrees of intrinsic Z-Y'-X'' (nalgebra's `euler_angles` returns (x, y, z)).
fn euler_zyx_deg(rotation: &UnitQuaternion<f64>) -> [f64; 3] {
    let (x, y, z) = rotation.euler_angles();
    [z.to_degrees(), y.to_degrees(), x.to_degrees()]
}
