//! The one error a skeleton file or a scaling can get: the first problem found.

use std::path::PathBuf;

/// Why a skeleton file or a scaling was rejected: the first problem found.
#[derive(Debug, thiserror::Error)]
pub enum SkeletonError {
    /// The file could not be read.
    #[error("cannot read skeleton file {path}: {source}")]
    Io {
        /// The path given.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Not TOML, or not the schema (unknown or missing field, wrong type); the message names
    /// the line.
    #[error("skeleton file: {message}")]
    Syntax {
        /// The parser's message.
        message: String,
    },
    /// There are no segments.
    #[error("skeleton has no segments")]
    Empty,
    /// Two segments share a name.
    #[error("segment name `{name}` is used twice (segments {first} and {second})")]
    DuplicateSegment {
        /// The repeated name.
        name: String,
        /// Index of the first use.
        first: usize,
        /// Index of the second use.
        second: usize,
    },
    /// Two joints share a name.
    #[error("joint name `{name}` is used by segments `{first}` and `{second}`")]
    DuplicateJoint {
        /// The repeated joint name.
        name: String,
        /// The first segment using it.
        first: String,
        /// The second segment using it.
        second: String,
    },
    /// A parent name is not a segment.
    #[error("segment `{segment}` names unknown parent `{parent}`")]
    UnknownParent {
        /// The segment with the bad parent.
        segment: String,
        /// The unknown name.
        parent: String,
    },
    /// More than one segment has no parent.
    #[error("segments `{first}` and `{second}` both have no parent; a skeleton has one root")]
    TwoRoots {
        /// The first root.
        first: String,
        /// The second root.
        second: String,
    },
    /// Every segment has a parent, so there is no root.
    #[error("every segment has a parent: no root")]
    NoRoot,
    /// The root is not listed first (joint `k` is segment `k + 1` only with the root first).
    #[error("the root segment `{root}` must be listed first")]
    RootNotFirst {
        /// The root's name.
        root: String,
    },
    /// Parents form a cycle that never reaches the root.
    #[error("segments form a cycle: {}", cycle.join(" -> "))]
    Cycle {
        /// The segments of the cycle, each followed by its parent, first repeated last.
        cycle: Vec<String>,
    },
    /// A non-root segment lacks a joint name, or the root has one.
    #[error("segment `{segment}`: {problem}")]
    JointName {
        /// The segment.
        segment: String,
        /// What is wrong.
        problem: &'static str,
    },
    /// A sensor names a segment that does not exist.
    #[error("{kind} sensor #{entry} is on segment `{segment}`, which does not exist")]
    SensorOnNoSegment {
        /// `imu` or `ir`.
        kind: &'static str,
        /// Its position in the file's list of that kind (0-based).
        entry: usize,
        /// The unknown segment name.
        segment: String,
    },
    /// A segment has two IR slots.
    #[error("segment `{segment}` has more than one IR sensor")]
    TwoIrSensors {
        /// The segment.
        segment: String,
    },
    /// The nominal height is not a finite number > 0.
    #[error("skeleton `height` is {height} m, not a finite number > 0")]
    BadHeight {
        /// The rejected height, metres.
        height: f64,
    },
    /// A value is out of range (a non-positive or non-finite length, a direction that is not
    /// unit, a rotation that is not unit, a non-finite position or scale factor).
    #[error("segment `{segment}`: `{field}` {problem}")]
    BadValue {
        /// The segment the value belongs to.
        segment: String,
        /// The field (`length`, `bone_direction`, `imu[0].rotation`, …).
        field: String,
        /// What is wrong with it, with the value.
        problem: String,
    },
}
