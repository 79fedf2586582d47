//! The magnetic field the sensors see: Earth's field with a set strength and inclination,
//! plus indoor disturbances from ferromagnetic objects in the room, modelled as magnetic
//! dipoles, so the field changes as the subject moves about (a walking subject passes them).

use nalgebra::Vector3;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Earth's field at the site.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EarthField {
    /// Total intensity, µT.
    pub strength_ut: f64,
    /// Inclination (dip) below the horizontal, degrees.
    pub inclination_deg: f64,
}

impl Default for EarthField {
    /// Central Europe: 49 µT, 66° dip (Berlin, where BROAD was recorded).
    fn default() -> Self {
        Self {
            strength_ut: 49.0,
            inclination_deg: 66.0,
        }
    }
}

impl EarthField {
    /// The field vector in ENU, µT (magnetic north along +y: the simulator sets declination
    /// to zero so that magnetic and grid north coincide).
    pub fn enu(&self) -> Vector3<f64> {
        let dip = self.inclination_deg.to_radians();
        Vector3::new(
            0.0,
            self.strength_ut * dip.cos(),
            -self.strength_ut * dip.sin(),
        )
    }
}

/// A magnetic dipole in the room.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dipole {
    /// Position, ENU, m.
    pub position: Vector3<f64>,
    /// Magnetic moment, A·m².
    pub moment: Vector3<f64>,
}

/// Earth's field plus the room's dipoles.
#[derive(Debug, Clone)]
pub struct MagneticEnvironment {
    earth: Vector3<f64>,
    dipoles: Vec<Dipole>,
}

/// Least horizontal distance of a room dipole from the subject's path, m.
pub const PATH_CLEARANCE_M: f64 = 1.2;

/// µ0/4π in µT·m/A.
const MU0_OVER_4PI_UT: f64 = 0.1;

impl MagneticEnvironment {
    /// Earth's field with `count` random dipoles placed 1–4 m from a point of the subject's
    /// `path`, near floor to waist height (furniture, radiators, reinforced floors), with
    /// moments of 2–15 A·m² (a few µT at a metre), each at least [`PATH_CLEARANCE_M`]
    /// (horizontally) from every point of `path` (the best of 32 tries if none is clear).
    pub fn new(
        rng: &mut ChaCha8Rng,
        earth: EarthField,
        count: usize,
        path: &[Vector3<f64>],
    ) -> Self {
        let clearance = |p: &Vector3<f64>| {
            path.iter()
                .map(|q| (p.xy() - q.xy()).norm())
                .fold(f64::INFINITY, f64::min)
        };
        let dipoles = (0..count)
            .map(|_| {
                let mut best: Option<(f64, Vector3<f64>)> = None;
                for _ in 0..32 {
                    let centre = match path.len() {
                        0 => Vector3::zeros(),
                        n => path[rng.random_range(0..n)],
                    };
                    let bearing = rng.random_range(0.0..std::f64::consts::TAU);
                    let distance = rng.random_range(1.0..4.0);
                    let candidate = Vector3::new(
                        centre.x + distance * bearing.cos(),
                        centre.y + distance * bearing.sin(),
                        rng.random_range(0.0..1.0),
                    );
                    let clear = clearance(&candidate);
                    if best.is_none_or(|(c, _)| clear > c) {
                        best = Some((clear, candidate));
                    }
                    if clear >= PATH_CLEARANCE_M {
                        break;
                    }
                }
                let position = best.map(|(_, p)| p).unwrap_or_default();
                let direction = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                )
                .try_normalize(1e-9)
                .unwrap_or(Vector3::z());
                Dipole {
                    position,
                    moment: direction * rng.random_range(2.0..15.0),
                }
            })
            .collect();
        Self {
            earth: earth.enu(),
            dipoles,
        }
    }

    /// Earth's field alone.
    pub fn undisturbed(earth: EarthField) -> Self {
        Self {
            earth: earth.enu(),
            dipoles: Vec::new(),
        }
    }

    /// The field at `position` (ENU, m), ENU, µT. Distances below 0.3 m are treated as 0.3 m:
    /// the sensors never touch an object.
    pub fn field(&self, position: &Vector3<f64>) -> Vector3<f64> {
        let mut field = self.earth;
        for dipole in &self.dipoles {
            let r = position - dipole.position;
            let distance = r.norm().max(0.3);
            let r_hat = r / r.norm().max(1e-9);
            field += MU0_OVER_4PI_UT * (3.0 * r_hat * r_hat.dot(&dipole.moment) - dipole.moment)
                / distance.powi(3);
        }
        field
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn earth_field_has_its_dip_and_strength() {
        let field = EarthField::default().enu();
        assert!((field.norm() - 49.0).abs() < 1e-9);
        let dip = (-field.z).atan2(field.y).to_degrees();
        assert!((dip - 66.0).abs() < 1e-9);
        assert_eq!(field.x, 0.0);
    }

    #[test]
    fn dipoles_fall_off_with_the_cube_of_distance() {
        let env = MagneticEnvironment {
            earth: Vector3::zeros(),
            dipoles: vec![Dipole {
                position: Vector3::zeros(),
                moment: Vector3::new(0.0, 0.0, 10.0),
            }],
        };
        let near = env.field(&Vector3::new(0.0, 0.0, 1.0));
        let far = env.field(&Vector3::new(0.0, 0.0, 2.0));
        // On the axis B = 2·(µ0/4π)·m/r³ = 2 µT at 1 m.
        assert!((near.z - 2.0).abs() < 1e-12);
        assert!((near.z / far.z - 8.0).abs() < 1e-9);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let path = vec![Vector3::zeros(), Vector3::new(3.0, 0.0, 0.0)];
        let room = MagneticEnvironment::new(&mut rng, EarthField::default(), 3, &path);
        for dipole in &room.dipoles {
            for p in &path {
                assert!((dipole.position.xy() - p.xy()).norm() >= PATH_CLEARANCE_M - 1e-9);
            }
        }
        let delta = room.field(&Vector3::new(0.0, 0.0, 1.0)) - EarthField::default().enu();
        assert!(delta.norm() > 0.01 && delta.norm() < 20.0, "{delta}");
    }
}
