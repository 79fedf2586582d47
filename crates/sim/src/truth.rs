//! Ground truth of one 30 fps frame: what the optical tracker gave the paper, and more —
//! every quantity the estimators are judged or trained on.

use nalgebra::{Point3, UnitQuaternion};
use serde::{Deserialize, Serialize};

/// Ground truth at one frame time. Per-IMU lists are in the skeleton's flat IMU order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthFrame {
    /// Frame number from the trial start (30 fps).
    pub frame: u64,
    /// Hub time, ns.
    pub time_ns: u64,
    /// `q_earth_segment` per segment (ENU).
    #[serde(with = "mocap_kinematics::wxyz::vec")]
    pub q_earth_segment: Vec<UnitQuaternion<f64>>,
    /// Segment origins (proximal joints), ENU, m.
    pub segment_origins: Vec<Point3<f64>>,
    /// Joint rotations `q_parent_child`, joint order (segment k + 1).
    #[serde(with = "mocap_kinematics::wxyz::vec")]
    pub q_parent_child: Vec<UnitQuaternion<f64>>,
    /// Each sensor's true displacement `q_segment_sensor` (R_S^B).
    #[serde(with = "mocap_kinematics::wxyz::vec")]
    pub q_segment_sensor: Vec<UnitQuaternion<f64>>,
    /// Each sensor's true orientation `q_earth_sensor`.
    #[serde(with = "mocap_kinematics::wxyz::vec")]
    pub q_earth_sensor: Vec<UnitQuaternion<f64>>,
    /// Each sensor's position, ENU, m.
    pub sensor_positions: Vec<Point3<f64>>,
    /// The true garment-to-skin gap at each IMU's IR sensor, mm (`None` without one).
    pub ir_gap_mm: Vec<Option<f64>>,
}
