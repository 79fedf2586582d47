//! The skeleton: named segments in a tree rooted at the head, their rest-pose bones, and the
//! sensor slots the garment puts on them. Loaded from TOML (`file`) and validated once, so
//! every other module can index without checking.

mod error;
mod file;

pub use error::SkeletonError;

use std::ops::Range;

use nalgebra::{Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// The garment piece a segment's sensors are sewn into; slip is correlated within one piece.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Garment {
    /// The hat (head).
    Hat,
    /// The jacket (chest and arms).
    Jacket,
    /// The gloves (hands).
    Gloves,
    /// The pants (pelvis and legs).
    Pants,
    /// The shoes (feet).
    Shoes,
}

/// One IMU slot: its nominal mount on the segment, before the garment slides.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSlot {
    /// Position on the body surface, segment frame, metres from the segment origin.
    pub position: Vector3<f64>,
    /// Nominal sensor-to-segment rotation `q_segment_sensor` (the paper's `R_S^B`).
    pub q_segment_sensor: UnitQuaternion<f64>,
}

/// One IR proximity slot: where it sits and the direction it looks along (towards the skin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IrSlot {
    /// Position on the garment, segment frame, metres from the segment origin.
    pub position: Vector3<f64>,
    /// Viewing direction, unit, segment frame.
    pub direction: Unit<Vector3<f64>>,
}

/// One body segment of a validated [`Skeleton`].
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    name: String,
    parent: Option<usize>,
    joint_name: Option<String>,
    garment: Garment,
    bone_direction: Unit<Vector3<f64>>,
    length: f64,
    attach: Vector3<f64>,
    imus: Vec<ImuSlot>,
    ir: Option<IrSlot>,
}

impl Segment {
    /// The segment's name (`left_forearm`).
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Index of the parent segment; `None` for the root.
    pub fn parent(&self) -> Option<usize> {
        self.parent
    }
    /// Name of the joint to the parent (`left_elbow`); `None` for the root.
    pub fn joint_name(&self) -> Option<&str> {
        self.joint_name.as_deref()
    }
    /// The garment piece its sensors are in.
    pub fn garment(&self) -> Garment {
        self.garment
    }
    /// Direction of the bone from the segment origin at rest, unit, segment frame.
    pub fn bone_direction(&self) -> Unit<Vector3<f64>> {
        self.bone_direction
    }
    /// Bone length, metres.
    pub fn length(&self) -> f64 {
        self.length
    }
    /// The bone end in the segment frame, metres: `bone_direction · length`.
    pub fn bone_end(&self) -> Vector3<f64> {
        self.bone_direction.into_inner() * self.length
    }
    /// Where this segment's origin sits in the parent's frame, metres from the parent's
    /// origin (zero for the root).
    pub fn attach(&self) -> Vector3<f64> {
        self.attach
    }
    /// The IMU slots on this segment; the position in this slice is the IMU index within
    /// the segment.
    pub fn imus(&self) -> &[ImuSlot] {
        &self.imus
    }
    /// The IR slot, if the segment has one.
    pub fn ir(&self) -> Option<&IrSlot> {
        self.ir.as_ref()
    }
}

/// A joint: the rotation `q_parent_child` between a non-root segment and its parent. Joint `k`
/// is segment `k + 1` (the root is segment 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Joint<'a> {
    /// Joint index, `0..skeleton.joint_count()`.
    pub index: usize,
    /// Biomechanical name (`neck`, `left_knee`).
    pub name: &'a str,
    /// Index of the parent segment.
    pub parent: usize,
    /// Index of the child segment (`index + 1`).
    pub child: usize,
}

/// One IMU slot with its place in the skeleton.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuRef<'a> {
    /// Flat index over the whole skeleton (segment-major), the index of every per-IMU slice.
    pub imu: usize,
    /// The segment it is on.
    pub segment: usize,
    /// Its index within the segment.
    pub index_in_segment: usize,
    /// The slot itself.
    pub slot: &'a ImuSlot,
}

/// A validated skeleton. Segment indices are stable (the file's order) and are what the wire
/// format's slot carries; per-IMU slices everywhere use the flat, segment-major IMU order of
/// [`Skeleton::imu_slots`].
///
/// The file: top-level `name` and optional `height` (m); one `[[segment]]` table per segment
/// in index order, the root first (`name`, `parent`, `joint`, `garment`, `bone_direction`,
/// `length` in m, optional `attach` in m); one `[[imu]]` per IMU slot (`segment`,
/// `position` in m, `rotation` = `q_segment_sensor` as `[w, x, y, z]`), numbered within
/// its segment in file order; at most one `[[ir]]` per segment (`segment`, `position`,
/// `direction`). Unknown fields are errors. The shipped files are commented examples.
///
/// ```
/// use mocap_kinematics::Skeleton;
///
/// let skeleton = Skeleton::from_toml_str(r#"
///     name = "head_and_chest"
///     [[segment]]
///     name = "head"
///     garment = "hat"
///     bone_direction = [0.0, 0.0, 1.0]
///     length = 0.32
///     [[segment]]
///     name = "chest"
///     parent = "head"
///     joint = "neck"
///     garment = "jacket"
///     bone_direction = [0.0, 0.0, -1.0]
///     length = 0.38
///     attach = [0.0, 0.0, 0.0]
///     [[imu]]
///     segment = "head"
///     position = [0.0, 0.0, 0.32]
///     rotation = [1.0, 0.0, 0.0, 0.0]
/// "#)?;
/// assert_eq!(skeleton.joints().next().unwrap().name, "neck");
/// assert_eq!(skeleton.imu_count(), 1);
///
/// let broken = Skeleton::from_toml_str(r#"
///     name = "broken"
///     [[segment]]
///     name = "head"
///     garment = "hat"
///     bone_direction = [0.0, 0.0, 1.0]
///     length = 0.32
///     [[imu]]
///     segment = "neck"
///     position = [0.0, 0.0, 0.0]
///     rotation = [1.0, 0.0, 0.0, 0.0]
/// "#);
/// assert_eq!(
///     broken.unwrap_err().to_string(),
///     "imu sensor #0 is on segment `neck`, which does not exist"
/// );
/// # Ok::<(), mocap_kinematics::SkeletonError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    name: String,
    height: Option<f64>,
    segments: Vec<Segment>,
    /// Root first, each parent before its children (breadth-first).
    walk_order: Vec<usize>,
    /// `imu_start[s]..imu_start[s + 1]` is segment `s`'s flat IMU range.
    imu_start: Vec<usize>,
}

const DEFAULT_13: &str = include_str!("../../skeletons/default_13.toml");
const DEFAULT_13_2IMU: &str = include_str!("../../skeletons/default_13_2imu.toml");
const DEFAULT_15: &str = include_str!("../../skeletons/default_15.toml");

impl Skeleton {
    /// Parses and validates a skeleton from TOML text (schema in `skeletons/default_13.toml`).
    pub fn from_toml_str(text: &str) -> Result<Self, SkeletonError> {
        file::parse(text)
    }

    /// Reads, parses and validates a skeleton file.
    pub fn from_path(path: impl AsRef<std::path::Path>) -> Result<Self, SkeletonError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| SkeletonError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text)
    }

    /// The skeleton as TOML in the file schema (attach points written out), which
    /// [`Skeleton::from_toml_str`] reads back to an equal skeleton.
    pub fn to_toml_string(&self) -> String {
        file::write(self)
    }

    /// The default 13-segment body (1.75 m adult, rooted at the head), 1 IMU + 1 IR per
    /// segment.
    pub fn default_13() -> Self {
        Self::shipped(DEFAULT_13)
    }

    /// The default 13-segment body with 2 IMUs + 1 IR per segment (the paper's best layout).
    pub fn default_13_2imu() -> Self {
        Self::shipped(DEFAULT_13_2IMU)
    }

    /// The default body with feet (15 segments, shoes), 1 IMU + 1 IR per segment.
    pub fn default_15() -> Self {
        Self::shipped(DEFAULT_15)
    }

    fn shipped(text: &str) -> Self {
        // The shipped files are part of the crate and are checked by its tests.
        Self::from_toml_str(text).expect("a shipped skeleton file is valid")
    }

    /// The skeleton's name (`default_13`).
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The subject height the lengths are for, metres, if the file states it.
    pub fn nominal_height(&self) -> Option<f64> {
        self.height
    }
    /// All segments in index order.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }
    /// Number of segments.
    pub fn segment_count(&self) -> usize {
        self.segments.len()
    }
    /// The segment at an index.
    pub fn segment(&self, index: usize) -> Option<&Segment> {
        self.segments.get(index)
    }
    /// Index of the segment with this name.
    pub fn segment_index(&self, name: &str) -> Option<usize> {
        self.segments.iter().position(|s| s.name == name)
    }
    /// The root segment's index (always 0: validation requires the root first).
    pub fn root(&self) -> usize {
        0
    }
    /// Segment indices with each parent before its children, root first.
    pub fn walk_order(&self) -> &[usize] {
        &self.walk_order
    }
    /// Number of joints (segments less the root).
    pub fn joint_count(&self) -> usize {
        self.segments.len() - 1
    }
    /// The joints in order: joint `k` is segment `k + 1`.
    pub fn joints(&self) -> impl ExactSizeIterator<Item = Joint<'_>> + '_ {
        self.segments[1..]
            .iter()
            .enumerate()
            .map(|(index, s)| Joint {
                index,
                name: s.joint_name.as_deref().unwrap_or_default(),
                parent: s.parent.unwrap_or_default(),
                child: index + 1,
            })
    }
    /// Index of the joint with this biomechanical name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints().position(|j| j.name == name)
    }
    /// The joint names in joint order.
    pub fn joint_names(&self) -> Vec<String> {
        self.joints().map(|j| j.name.to_owned()).collect()
    }
    /// Total number of IMU slots.
    pub fn imu_count(&self) -> usize {
        self.imu_start[self.segments.len()]
    }
    /// Number of IR slots.
    pub fn ir_count(&self) -> usize {
        self.segments.iter().filter(|s| s.ir.is_some()).count()
    }
    /// The flat IMU indices of a segment's slots (empty for an unknown segment).
    pub fn imu_range(&self, segment: usize) -> Range<usize> {
        match (
            self.imu_start.get(segment),
            segment
                .checked_add(1)
                .and_then(|next| self.imu_start.get(next)),
        ) {
            (Some(&start), Some(&end)) => start..end,
            _ => 0..0,
        }
    }
    /// The flat index of IMU `index_in_segment` on `segment`.
    pub fn imu_index(&self, segment: usize, index_in_segment: usize) -> Option<usize> {
        let range = self.imu_range(segment);
        (index_in_segment < range.len()).then(|| range.start + index_in_segment)
    }
    /// Every IMU slot in flat order.
    pub fn imu_slots(&self) -> impl Iterator<Item = ImuRef<'_>> + '_ {
        self.segments
            .iter()
            .enumerate()
            .flat_map(move |(segment, s)| {
                s.imus
                    .iter()
                    .enumerate()
                    .map(move |(index_in_segment, slot)| ImuRef {
                        imu: self.imu_start[segment] + index_in_segment,
                        segment,
                        index_in_segment,
                        slot,
                    })
            })
    }
    /// The segment an IMU (flat index) is on.
    pub fn imu_segment(&self, imu: usize) -> Option<usize> {
        (imu < self.imu_count()).then(|| self.imu_start.partition_point(|&start| start <= imu) - 1)
    }
    /// The nominal `q_segment_sensor` of every IMU, flat order.
    pub fn nominal_displacements(&self) -> Vec<UnitQuaternion<f64>> {
        self.imu_slots().map(|r| r.slot.q_segment_sensor).collect()
    }

    /// A copy scaled per segment: `factor(segment)` (finite, > 0) multiplies the segment's
    /// length and its sensor positions, and the attach points of its children (they sit in
    /// its frame), so default attach points stay at the scaled bone end. Rotations are kept.
    /// This is how a subject of another height or build is made from a default body.
    pub fn scaled_by(
        &self,
        mut factor: impl FnMut(&Segment) -> f64,
    ) -> Result<Self, SkeletonError> {
        let mut factors = Vec::with_capacity(self.segments.len());
        for s in &self.segments {
            let f = factor(s);
            if !(f.is_finite() && f > 0.0) {
                return Err(SkeletonError::BadValue {
                    segment: s.name.clone(),
                    field: "scale factor".into(),
                    problem: format!("is {f}, not a finite number > 0"),
                });
            }
            factors.push(f);
        }
        let mut scaled = self.clone();
        for (s, &f) in scaled.segments.iter_mut().zip(&factors) {
            s.length *= f;
            s.attach *= s.parent.map_or(1.0, |p| factors[p]);
            for imu in &mut s.imus {
                imu.position *= f;
            }
            if let Some(ir) = &mut s.ir {
                ir.position *= f;
            }
        }
        scaled.height = None;
        Ok(scaled)
    }

    /// The same skeleton stating the subject height its lengths are for (metres, finite, > 0).
    pub fn with_nominal_height(mut self, height: f64) -> Result<Self, SkeletonError> {
        if !(height.is_finite() && height > 0.0) {
            return Err(SkeletonError::BadHeight { height });
        }
        self.height = Some(height);
        Ok(self)
    }
}
