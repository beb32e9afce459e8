//! Formation geometry (MODEL.md section 3).
//!
//! ```text
//! delta = d [c rho c sigma, c rho s sigma, s rho]       points from the follower to the leader
//! p_Fd = p_L - Rz(psi_L) delta
//! v_Fd = v_L - psi_L' Rz'(psi_L) delta
//! a_Fd = v_L' - (psi_L'' Rz'(psi_L) + psi_L'^2 Rz''(psi_L)) delta
//! psi_Fd = psi_L
//! ```

use crate::Target;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Desired distance, incidence and bearing of one follower.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Geometry {
    pub d_m: f64,
    pub rho_rad: f64,
    pub sigma_rad: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    #[error("d must be a finite distance > 0 m, got {0}")]
    Distance(f64),
    #[error("{name} must be finite, got {value}")]
    Angle { name: &'static str, value: f64 },
    #[error("followers {a} and {b} would be {separation_m:.3} m apart, less than the {min_m} m minimum")]
    TooClose { a: usize, b: usize, separation_m: f64, min_m: f64 },
    #[error("unknown formation shape {0:?} (expected line, v, column or ring)")]
    UnknownShape(String),
    #[error("spacing must be a finite distance > 0 m, got {0}")]
    Spacing(f64),
}

impl Geometry {
    pub fn validate(&self) -> Result<(), GeometryError> {
        if !(self.d_m.is_finite() && self.d_m > 0.0) {
            return Err(GeometryError::Distance(self.d_m));
        }
        for (name, value) in [("rho", self.rho_rad), ("sigma", self.sigma_rad)] {
            if !value.is_finite() {
                return Err(GeometryError::Angle { name, value });
            }
        }
        Ok(())
    }

    /// `delta`, in the leader's heading frame.
    pub fn delta(&self) -> Vector3<f64> {
        let (sr, cr) = self.rho_rad.sin_cos();
        let (ss, cs) = self.sigma_rad.sin_cos();
        Vector3::new(cr * cs, cr * ss, sr) * self.d_m
    }

    /// The geometry that puts the follower at `offset` (follower minus leader, heading frame).
    pub fn from_offset(offset: Vector3<f64>) -> Self {
        let delta = -offset;
        let d = delta.norm();
        Self { d_m: d, rho_rad: (delta[2] / d).clamp(-1.0, 1.0).asin(), sigma_rad: delta[1].atan2(delta[0]) }
    }

    /// Follower position minus leader position in the heading frame, `-delta`.
    pub fn offset(&self) -> Vector3<f64> {
        -self.delta()
    }
}

/// What a follower needs of its leader at one instant (MODEL.md section 3): the leader's true
/// acceleration and yaw derivatives, as its IMU measures them.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LeaderSample {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
    pub psi_rad: f64,
    pub psi_rate_rad_s: f64,
    pub psi_acc_rad_s2: f64,
}

/// The follower's target for `geometry` given the leader's sample.
#[inline]
pub fn follower_target(geometry: &Geometry, leader: &LeaderSample) -> Target {
    follower_target_from(&geometry.delta(), plant::trig::sin_cos(leader.psi_rad), leader)
}

/// [`follower_target`] from the geometry's `delta` and `(sin, cos)` of the leader's heading
/// ([`plant::trig::sin_cos`], as `follower_target` computes them),
/// for callers that keep them (the batched core computes each once, not once per use).
#[inline]
pub fn follower_target_from(delta: &Vector3<f64>, psi_sin_cos: (f64, f64), leader: &LeaderSample) -> Target {
    let (s, c) = psi_sin_cos;
    // Rz delta, Rz' delta and Rz'' delta in closed form (Rz'' delta = -(Rz delta) in x, y).
    let rz = Vector3::new(c * delta[0] - s * delta[1], s * delta[0] + c * delta[1], delta[2]);
    let rz1 = Vector3::new(-s * delta[0] - c * delta[1], c * delta[0] - s * delta[1], 0.0);
    let rz2 = Vector3::new(-rz[0], -rz[1], 0.0);
    let w = leader.psi_rate_rad_s;
    Target {
        p: leader.p - rz,
        v: leader.v - rz1 * w,
        a: leader.a - rz1 * leader.psi_acc_rad_s2 - rz2 * (w * w),
        psi_rad: leader.psi_rad,
    }
}

/// Named shapes for `n` followers with spacing `spacing_m`, as offsets in the leader's heading
/// frame (x forward, y left, z up), converted to `(d, rho, sigma)`:
/// - `line`: abreast, alternating left and right at `k * spacing`;
/// - `v`: two arms trailing at 45 degrees, alternating sides;
/// - `column`: in trail behind the leader;
/// - `ring`: evenly spaced on a horizontal circle of radius `spacing` around the leader,
///   starting behind it.
pub fn shape(name: &str, n: usize, spacing_m: f64) -> Result<Vec<Geometry>, GeometryError> {
    if !(spacing_m.is_finite() && spacing_m > 0.0) {
        return Err(GeometryError::Spacing(spacing_m));
    }
    let side = |i: usize| if i.is_multiple_of(2) { 1.0 } else { -1.0 };
    let rank = |i: usize| (i / 2 + 1) as f64;
    let offsets: Vec<Vector3<f64>> = match name {
        "line" => (0..n).map(|i| Vector3::new(0.0, side(i) * rank(i) * spacing_m, 0.0)).collect(),
        "v" => {
            let h = std::f64::consts::FRAC_1_SQRT_2;
            (0..n)
                .map(|i| Vector3::new(-h * rank(i) * spacing_m, side(i) * h * rank(i) * spacing_m, 0.0))
                .collect()
        }
        "column" => (0..n).map(|i| Vector3::new(-((i + 1) as f64) * spacing_m, 0.0, 0.0)).collect(),
        "ring" => (0..n)
            .map(|i| {
                let a = std::f64::consts::PI + std::f64::consts::TAU * i as f64 / n as f64;
                Vector3::new(a.cos(), a.sin(), 0.0) * spacing_m
            })
            .collect(),
        other => return Err(GeometryError::UnknownShape(other.to_string())),
    };
    Ok(offsets.into_iter().map(Geometry::from_offset).collect())
}

/// The default geometry of follower `i` of `n` when a scenario names only the first: the same
/// `d` and `rho`, bearings spread evenly around the leader from the scenario's `sigma`. All
/// followers stay `d` from the leader and at least `2 d cos(rho) sin(pi/n)` from each other.
pub fn spread(base: &Geometry, n: usize) -> Vec<Geometry> {
    (0..n)
        .map(|i| Geometry {
            sigma_rad: base.sigma_rad + std::f64::consts::TAU * i as f64 / n as f64,
            ..*base
        })
        .collect()
}

/// The closest two followers may be placed [m]: about one vehicle span (2 x 0.17 m arms plus
/// rotors). The coordinator and the web API both refuse closer formations with this value.
pub const MIN_SEPARATION_M: f64 = 0.3;

/// Refuses formations that put two followers (or a follower and the leader) closer than `min_m`.
pub fn check_separation(geometries: &[Geometry], min_m: f64) -> Result<(), GeometryError> {
    for g in geometries {
        g.validate()?;
    }
    for a in 0..geometries.len() {
        for b in a + 1..geometries.len() {
            let separation_m = (geometries[a].offset() - geometries[b].offset()).norm();
            if separation_m < min_m {
                return Err(GeometryError::TooClose { a, b, separation_m, min_m });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use plant::rotation::{rz, rz_prime, rz_second};
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_3, FRAC_PI_6, PI};

    fn leader(psi: f64) -> LeaderSample {
        LeaderSample {
            p: Vector3::new(1.0, 2.0, 3.0),
            v: Vector3::new(0.5, -0.2, 0.1),
            a: Vector3::new(0.0, 0.3, -0.1),
            psi_rad: psi,
            psi_rate_rad_s: 0.4,
            psi_acc_rad_s2: -0.2,
        }
    }

    #[test]
    fn path1_geometry_by_hand() {
        // d = 2, rho = -pi/6, sigma = pi/6, psi = 0: delta = 2 [3/4, sqrt(3)/4, -1/2].
        let g = Geometry { d_m: 2.0, rho_rad: -FRAC_PI_6, sigma_rad: FRAC_PI_6 };
        let l = LeaderSample { psi_rate_rad_s: 0.0, psi_acc_rad_s2: 0.0, ..leader(0.0) };
        let t = follower_target(&g, &l);
        assert_relative_eq!(t.p, Vector3::new(1.0 - 1.5, 2.0 - 3f64.sqrt() / 2.0, 4.0), epsilon = 1e-12);
        assert_relative_eq!(t.v, l.v, epsilon = 1e-15);
        assert_eq!(t.psi_rad, 0.0);
    }

    #[test]
    fn path2_geometry_by_hand() {
        // d = 3, rho = 0, sigma = pi/6, psi = pi/6: Rz delta = 3 [cos(pi/3), sin(pi/3), 0].
        let g = Geometry { d_m: 3.0, rho_rad: 0.0, sigma_rad: FRAC_PI_6 };
        let l = LeaderSample { psi_rate_rad_s: 0.0, psi_acc_rad_s2: 0.0, ..leader(FRAC_PI_6) };
        let t = follower_target(&g, &l);
        assert_relative_eq!(t.p, Vector3::new(1.0 - 1.5, 2.0 - 1.5 * 3f64.sqrt(), 3.0), epsilon = 1e-12);
    }

    #[test]
    fn bearing_minus_half_pi_puts_follower_on_the_left() {
        // sigma = -pi/2, rho = pi/12 (the square test), heading pi/2: delta = d [0, -c, s].
        // In the world, Rz(pi/2) [0, -c, s] = [c, 0, s], so the follower is at -x and below.
        let g = Geometry { d_m: 2.0, rho_rad: PI / 12.0, sigma_rad: -FRAC_PI_2 };
        let l = LeaderSample { p: Vector3::zeros(), psi_rad: FRAC_PI_2, ..LeaderSample::default() };
        let t = follower_target(&g, &l);
        let c = 2.0 * (PI / 12.0).cos();
        let s = 2.0 * (PI / 12.0).sin();
        assert_relative_eq!(t.p, Vector3::new(-c, 0.0, -s), epsilon = 1e-12);
    }

    #[test]
    fn derivatives_match_the_matrix_form() {
        for (psi, rho, sigma) in [(0.3, -FRAC_PI_6, FRAC_PI_3), (-2.0, 0.2, -1.0), (PI, 0.0, 0.0)] {
            let g = Geometry { d_m: 2.5, rho_rad: rho, sigma_rad: sigma };
            let l = leader(psi);
            let t = follower_target(&g, &l);
            let d = g.delta();
            let w = l.psi_rate_rad_s;
            assert_relative_eq!(t.p, l.p - rz(psi) * d, epsilon = 1e-12);
            assert_relative_eq!(t.v, l.v - rz_prime(psi) * d * w, epsilon = 1e-12);
            assert_relative_eq!(
                t.a,
                l.a - (rz_prime(psi) * l.psi_acc_rad_s2 + rz_second(psi) * w * w) * d,
                epsilon = 1e-12
            );
        }
    }

    #[test]
    fn shapes_are_collision_free_and_round_trip() {
        for name in ["line", "v", "column", "ring"] {
            for n in 1..=12 {
                let gs = shape(name, n, 1.5).expect("known shape");
                assert_eq!(gs.len(), n);
                check_separation(&gs, 0.5).unwrap_or_else(|e| panic!("{name} {n}: {e}"));
                for g in &gs {
                    assert!(g.d_m >= 1.0, "{name}: follower too close to the leader");
                }
            }
        }
        assert!(matches!(shape("star", 3, 1.0), Err(GeometryError::UnknownShape(_))));
        let g = Geometry { d_m: 2.0, rho_rad: -0.4, sigma_rad: 2.0 };
        let back = Geometry::from_offset(g.offset());
        assert_relative_eq!(back.d_m, g.d_m, epsilon = 1e-12);
        assert_relative_eq!(back.rho_rad, g.rho_rad, epsilon = 1e-12);
        assert_relative_eq!(back.sigma_rad, g.sigma_rad, epsilon = 1e-12);
    }

    #[test]
    fn same_spot_is_refused() {
        let g = Geometry { d_m: 2.0, rho_rad: 0.0, sigma_rad: 0.0 };
        assert!(matches!(check_separation(&[g, g], 0.3), Err(GeometryError::TooClose { .. })));
        assert!(check_separation(&spread(&g, 4), 0.3).is_ok());
        assert!(matches!(Geometry { d_m: 0.0, ..g }.validate(), Err(GeometryError::Distance(_))));
    }
}
