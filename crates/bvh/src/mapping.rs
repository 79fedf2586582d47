//! The rig mapping: which BVH joint drives each target segment, and how its local frame turns
//! into our segment frame. Read from TOML (format in the crate docs), validated on
//! construction; [`RigMapping::cmu`] is the built-in mapping for ../shared/data/motion/cmu.

use std::collections::BTreeMap;

use nalgebra::{Unit, Vector3};
use serde::Deserialize;

use crate::error::MappingError;
use crate::segment::Segment;

/// The CMU mapping's TOML text (`rigs/cmu.toml`), for copying as a template.
pub const CMU_MAPPING_TOML: &str = include_str!("../rigs/cmu.toml");

/// A validated rig mapping. Joint names are only checked against a skeleton when the mapping
/// is applied ([`crate::retarget`]), so one mapping serves every file of a rig.
#[derive(Debug, Clone, PartialEq)]
pub struct RigMapping {
    name: String,
    unit_m: f64,
    up: Unit<Vector3<f64>>,
    segments: Vec<SegmentMapping>,
}

/// How one target segment is read off one BVH joint.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentMapping {
    /// The target segment.
    pub segment: Segment,
    /// The BVH joint whose frame carries the segment.
    pub joint: String,
    /// Where the segment's bone direction lies in the joint's local frame.
    pub bone: BoneSpec,
    /// Which segment axis the twist reference gives.
    pub twist_axis: TwistAxis,
    /// The twist reference in the joint's local frame (unit); it is projected off the bone.
    pub twist_local: Unit<Vector3<f64>>,
}

/// Where a segment's bone direction lies in its joint's local frame.
#[derive(Debug, Clone, PartialEq)]
pub enum BoneSpec {
    /// A fixed direction in the joint's local frame.
    Local(Unit<Vector3<f64>>),
    /// From the joint toward this direct child joint.
    Toward(String),
    /// From this direct child joint toward the joint (the chest: from the neck down).
    From(String),
}

/// The segment axis that a mapping's twist reference stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TwistAxis {
    /// Segment +x (anterior in the T-pose): TOML key `forward`.
    Forward,
    /// Segment +y: TOML key `left`.
    Left,
    /// Segment +z: TOML key `up`.
    Up,
}

impl TwistAxis {
    /// The axis in the segment frame.
    pub fn vector(self) -> Vector3<f64> {
        match self {
            TwistAxis::Forward => Vector3::x(),
            TwistAxis::Left => Vector3::y(),
            TwistAxis::Up => Vector3::z(),
        }
    }

    /// The TOML key.
    pub fn key(self) -> &'static str {
        match self {
            TwistAxis::Forward => "forward",
            TwistAxis::Left => "left",
            TwistAxis::Up => "up",
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMapping {
    #[serde(default)]
    name: String,
    unit_m: f64,
    up: RawDirection,
    segments: BTreeMap<String, RawSegment>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSegment {
    joint: String,
    bone: RawBone,
    forward: Option<RawDirection>,
    left: Option<RawDirection>,
    up: Option<RawDirection>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawDirection {
    Axis(String),
    Vector([f64; 3]),
}

#[derive(Deserialize)]
#[serde(untagged)]
enum RawBone {
    Direction(RawDirection),
    Toward { toward: String },
    From { from: String },
}

impl RawDirection {
    fn resolve(&self, owner: &str, what: &'static str) -> Result<Unit<Vector3<f64>>, MappingError> {
        match self {
            RawDirection::Axis(text) => parse_axis(text).ok_or_else(|| MappingError::InvalidAxis {
                segment: owner.to_owned(),
                axis: text.clone(),
            }),
            RawDirection::Vector(vector) => {
                let direction = Vector3::from(*vector);
                if direction.iter().all(|value| value.is_finite()) && direction.norm() > 1e-9 {
                    Ok(Unit::new_normalize(direction))
                } else {
                    Err(MappingError::DegenerateVector {
                        segment: owner.to_owned(),
                        what,
                        vector: *vector,
                    })
                }
            }
        }
    }
}

/// `+x`, `-y`, … (a missing sign means `+`).
fn parse_axis(text: &str) -> Option<Unit<Vector3<f64>>> {
    let (sign, axis) = match text.trim() {
        rest if rest.starts_with('-') => (-1.0, &rest[1..]),
        rest if rest.starts_with('+') => (1.0, &rest[1..]),
        rest => (1.0, rest),
    };
    let vector = match axis {
        "x" | "X" => Vector3::x(),
        "y" | "Y" => Vector3::y(),
        "z" | "Z" => Vector3::z(),
        _ => return None,
    };
    Some(Unit::new_unchecked(vector * sign))
}

impl RigMapping {
    /// Parses and validates a mapping (format: crate docs).
    pub fn from_toml(text: &str) -> Result<RigMapping, MappingError> {
        let raw: RawMapping = toml::from_str(text).map_err(|error| MappingError::Toml {
            message: error.to_string(),
        })?;
        if !(raw.unit_m.is_finite() && raw.unit_m > 0.0) {
            return Err(MappingError::InvalidUnit { unit_m: raw.unit_m });
        }
        let up = raw.up.resolve("up", "up")?;
        let mut segments = Vec::with_capacity(raw.segments.len());
        for (name, raw_segment) in &raw.segments {
            let segment = Segment::from_name(name)
                .ok_or_else(|| MappingError::UnknownSegment { name: name.clone() })?;
            segments.push(resolve_segment(segment, raw_segment)?);
        }
        if let Some(missing) = Segment::REQUIRED
            .iter()
            .find(|required| !segments.iter().any(|mapped| mapped.segment == **required))
        {
            return Err(MappingError::MissingSegment {
                segment: missing.name(),
            });
        }
        segments.sort_by_key(|mapped| mapped.segment);
        Ok(RigMapping {
            name: raw.name,
            unit_m: raw.unit_m,
            up,
            segments,
        })
    }

    /// The built-in mapping for the CMU clips of ../shared/data/motion/cmu (Character Creator
    /// rig), from `rigs/cmu.toml`.
    pub fn cmu() -> RigMapping {
        // A compile-time constant, checked by this crate's tests.
        RigMapping::from_toml(CMU_MAPPING_TOML).expect("the built-in CMU mapping is valid")
    }

    /// The mapping's descriptive name (may be empty).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Metres per file unit (0.01 for centimetres).
    pub fn unit_m(&self) -> f64 {
        self.unit_m
    }

    /// The file axis that points up, in file coordinates.
    pub fn up(&self) -> Unit<Vector3<f64>> {
        self.up
    }

    /// The mapped segments, in segment index order.
    pub fn segments(&self) -> &[SegmentMapping] {
        &self.segments
    }
}

fn resolve_segment(segment: Segment, raw: &RawSegment) -> Result<SegmentMapping, MappingError> {
    let name = segment.name();
    let bone = match &raw.bone {
        RawBone::Direction(direction) => BoneSpec::Local(direction.resolve(name, "bone")?),
        RawBone::Toward { toward } => BoneSpec::Toward(toward.clone()),
        RawBone::From { from } => BoneSpec::From(from.clone()),
    };
    let references = [
        (TwistAxis::Forward, &raw.forward),
        (TwistAxis::Left, &raw.left),
        (TwistAxis::Up, &raw.up),
    ];
    let mut given = references
        .iter()
        .filter_map(|(axis, direction)| direction.as_ref().map(|direction| (*axis, direction)));
    let (Some((twist_axis, twist)), None) = (given.next(), given.next()) else {
        return Err(MappingError::TwistReference { segment: name });
    };
    if twist_axis.vector().cross(&segment.bone_direction()).norm() < 0.5 {
        return Err(MappingError::TwistAlongBone {
            segment: name,
            reference: twist_axis.key(),
        });
    }
    let twist_local = twist.resolve(name, twist_axis.key())?;
    if let BoneSpec::Local(bone_local) = &bone {
        check_apart(segment, bone_local, &twist_local)?;
    }
    Ok(SegmentMapping {
        segment,
        joint: raw.joint.clone(),
        bone,
        twist_axis,
        twist_local,
    })
}

/// The twist reference must stand at least 30° off the bone, or its projection is noise.
pub(crate) fn check_apart(
    segment: Segment,
    bone_local: &Vector3<f64>,
    twist_local: &Vector3<f64>,
) -> Result<(), MappingError> {
    let angle = bone_local.angle(twist_local);
    let off_axis = angle.min(std::f64::consts::PI - angle);
    if off_axis < 30f64.to_radians() {
        Err(MappingError::TwistNearlyParallel {
            segment: segment.name(),
            angle_deg: off_axis.to_degrees(),
        })
    } else {
        Ok(())
    }
}
