//! The values a datagram carries: the batch header, samples, sensor slots and the receiver's
//! slot limits.

use std::fmt;

use crate::error::LimitsError;

/// The per-datagram header: which node sent the batch, and when its samples were taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BatchHeader {
    /// The garment (one wearer's set of clothes) the node belongs to.
    pub garment_id: u16,
    /// The node (microcontroller) on that garment that sent the datagram.
    pub node_id: u8,
    /// Per-node datagram counter, +1 per datagram, wrapping from `u32::MAX` to 0; compare with
    /// [`sequence_gap`](crate::sequence_gap).
    pub sequence: u32,
    /// Device clock at tick 0 of the batch, µs since an epoch of the node's choosing (its boot).
    pub timestamp_us: u64,
    /// Time between two ticks of the node's sample clock, µs; never 0.
    pub sample_period_us: u32,
}

impl BatchHeader {
    /// Device time of a sample taken `tick` sample periods after the header timestamp, µs:
    /// `timestamp_us + tick · sample_period_us` (saturating; a u64 µs clock lasts 584 000 years).
    pub fn sample_time_us(&self, tick: u8) -> u64 {
        self.timestamp_us
            .saturating_add(u64::from(tick) * u64::from(self.sample_period_us))
    }
}

/// Where a sensor sits: a body segment of the skeleton and an IMU on it.
///
/// The segment index is the one of docs/conventions.md (0 = head, …, 12 = right shank).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Slot {
    /// Segment index (docs/conventions.md's skeleton table).
    pub segment: u8,
    /// Index of the IMU on that segment, 0 for the first.
    pub imu: u8,
}

impl fmt::Display for Slot {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "segment {} IMU {}", self.segment, self.imu)
    }
}

/// One reading of one sensor: the paper's 10 IMU channels plus its IR proximity channel.
///
/// Axes are the sensor's own frame `S` (right-handed, as the IMU's datasheet prints them). The
/// accelerometer reads specific force: at rest it reads +9.80665 m/s² along the sensor's up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// The sensor that took the reading.
    pub slot: Slot,
    /// Sample periods after the header timestamp at which the reading was taken.
    pub tick: u8,
    /// Specific force, m/s², sensor frame.
    pub accelerometer: [f32; 3],
    /// Angular velocity, rad/s, sensor frame.
    pub gyroscope: [f32; 3],
    /// Magnetic flux density, µT, sensor frame.
    pub magnetometer: [f32; 3],
    /// Die temperature of the IMU, °C.
    pub temperature: f32,
    /// Garment-to-skin gap from the IR proximity sensor, mm; `None` when the slot has no IR
    /// sensor or it gave no reading.
    pub ir_proximity: Option<f32>,
}

impl Sample {
    /// The first field, in wire order, that holds NaN or ±∞, with its value.
    pub(crate) fn first_non_finite(&self) -> Option<(SampleField, f32)> {
        use Axis::{X, Y, Z};
        let fields = [
            (SampleField::Accelerometer(X), self.accelerometer[0]),
            (SampleField::Accelerometer(Y), self.accelerometer[1]),
            (SampleField::Accelerometer(Z), self.accelerometer[2]),
            (SampleField::Gyroscope(X), self.gyroscope[0]),
            (SampleField::Gyroscope(Y), self.gyroscope[1]),
            (SampleField::Gyroscope(Z), self.gyroscope[2]),
            (SampleField::Magnetometer(X), self.magnetometer[0]),
            (SampleField::Magnetometer(Y), self.magnetometer[1]),
            (SampleField::Magnetometer(Z), self.magnetometer[2]),
            (SampleField::Temperature, self.temperature),
            // An absent reading's bytes carry no meaning, so only a present one is checked.
            (SampleField::IrProximity, self.ir_proximity.unwrap_or(0.0)),
        ];
        fields.into_iter().find(|(_, value)| !value.is_finite())
    }
}

/// An axis of a three-axis sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Axis {
    /// The sensor's x axis.
    X,
    /// The sensor's y axis.
    Y,
    /// The sensor's z axis.
    Z,
}

/// A floating-point field of a sample, as errors name it.
///
/// It displays as docs/protocol.md names it: `accelerometer.x`, `temperature`, `ir_proximity`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SampleField {
    /// An accelerometer axis.
    Accelerometer(Axis),
    /// A gyroscope axis.
    Gyroscope(Axis),
    /// A magnetometer axis.
    Magnetometer(Axis),
    /// The temperature.
    Temperature,
    /// The IR proximity reading.
    IrProximity,
}

impl fmt::Display for SampleField {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (channel, axis) = match self {
            Self::Accelerometer(axis) => ("accelerometer", Some(axis)),
            Self::Gyroscope(axis) => ("gyroscope", Some(axis)),
            Self::Magnetometer(axis) => ("magnetometer", Some(axis)),
            Self::Temperature => ("temperature", None),
            Self::IrProximity => ("ir_proximity", None),
        };
        match axis {
            Some(Axis::X) => write!(f, "{channel}.x"),
            Some(Axis::Y) => write!(f, "{channel}.y"),
            Some(Axis::Z) => write!(f, "{channel}.z"),
            None => f.write_str(channel),
        }
    }
}

/// The sensor slots a receiver accepts: its skeleton's segment count and IMUs per segment.
///
/// The wire can name 256 × 256 slots; the service knows its skeleton, so the decoder rejects
/// slots outside it rather than passing an index on that would overrun a per-segment table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SlotLimits {
    segments: u16,
    imus_per_segment: u16,
}

impl SlotLimits {
    /// Most of either count the wire can address (a `u8` index: 0..=255).
    pub const MAX_COUNT: u16 = 256;

    /// Accepts every slot the wire can name.
    pub const UNRESTRICTED: Self = Self {
        segments: Self::MAX_COUNT,
        imus_per_segment: Self::MAX_COUNT,
    };

    /// Limits for `segments` segments (count) with `imus_per_segment` IMUs each (count); both
    /// must be in 1..=256.
    pub fn new(segments: u16, imus_per_segment: u16) -> Result<Self, LimitsError> {
        let valid = 1..=Self::MAX_COUNT;
        if !valid.contains(&segments) || !valid.contains(&imus_per_segment) {
            return Err(LimitsError {
                segments,
                imus_per_segment,
            });
        }
        Ok(Self {
            segments,
            imus_per_segment,
        })
    }

    /// Number of segments, count; segment indices run 0..segments.
    pub fn segments(&self) -> u16 {
        self.segments
    }

    /// IMUs on each segment, count; IMU indices run 0..imus_per_segment.
    pub fn imus_per_segment(&self) -> u16 {
        self.imus_per_segment
    }

    /// Whether `slot` lies inside these limits.
    pub fn contains(&self, slot: Slot) -> bool {
        u16::from(slot.segment) < self.segments && u16::from(slot.imu) < self.imus_per_segment
    }
}

impl Default for SlotLimits {
    /// The default 13-segment skeleton of docs/conventions.md with 2 IMUs per segment (the
    /// paper's best model used two).
    fn default() -> Self {
        Self {
            segments: 13,
            imus_per_segment: 2,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_reject_empty_and_unaddressable_counts() {
        assert!(SlotLimits::new(0, 2).is_err());
        assert!(SlotLimits::new(13, 0).is_err());
        assert!(SlotLimits::new(257, 1).is_err());
        let limits = SlotLimits::new(256, 1).unwrap();
        assert!(limits.contains(Slot {
            segment: 255,
            imu: 0
        }));
        assert!(!limits.contains(Slot { segment: 0, imu: 1 }));
    }

    #[test]
    fn default_limits_accept_exactly_the_default_skeleton() {
        let limits = SlotLimits::default();
        assert!(limits.contains(Slot {
            segment: 12,
            imu: 1
        }));
        assert!(!limits.contains(Slot {
            segment: 13,
            imu: 0
        }));
        assert!(!limits.contains(Slot { segment: 0, imu: 2 }));
    }

    #[test]
    fn sample_time_counts_ticks_of_the_period() {
        let header = BatchHeader {
            garment_id: 1,
            node_id: 2,
            sequence: 3,
            timestamp_us: 1_000_000,
            sample_period_us: 10_000,
        };
        assert_eq!(header.sample_time_us(0), 1_000_000);
        assert_eq!(header.sample_time_us(3), 1_030_000);
        let late = BatchHeader {
            timestamp_us: u64::MAX - 1,
            ..header
        };
        assert_eq!(late.sample_time_us(255), u64::MAX);
    }

    #[test]
    fn fields_display_as_the_document_names_them() {
        assert_eq!(SampleField::Gyroscope(Axis::Y).to_string(), "gyroscope.y");
        assert_eq!(SampleField::IrProximity.to_string(), "ir_proximity");
        assert_eq!(SampleField::Temperature.to_string(), "temperature");
    }
}
