//! Leader references: the paper's two helical paths (closed form) and the flight tests as
//! chains of segments that start and end at rest, so the chain is twice differentiable.

use control::Target;
use nalgebra::Vector3;
use std::f64::consts::TAU;

/// The fastest cruise a waypoint reference may ask for [m/s].
pub const MAX_CRUISE_MPS: f64 = 5.0;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WaypointError {
    #[error("a waypoint reference needs at least 2 points, got {0}")]
    TooFew(usize),
    #[error("waypoint {0} is not finite")]
    NotFinite(usize),
    #[error("cruise speed must be in (0, {MAX_CRUISE_MPS}] m/s, got {0}")]
    Speed(f64),
    #[error("heading must be finite, got {0}")]
    Heading(f64),
}

/// A climbing circle: `x = r cos(w t)`, `y = r sin(w t)`, `z = z0 + climb t`, fixed heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub radius_m: f64,
    pub omega_rad_s: f64,
    pub z0_m: f64,
    pub climb_mps: f64,
    pub psi_rad: f64,
}

/// Minimum-jerk time scaling `s(u) = 10u^3 - 15u^4 + 6u^5` and its derivatives in `u`; zero
/// velocity and acceleration at both ends.
fn quintic(u: f64) -> (f64, f64, f64) {
    let u = u.clamp(0.0, 1.0);
    let u2 = u * u;
    let u3 = u2 * u;
    (
        u3 * (10.0 - 15.0 * u + 6.0 * u2),
        30.0 * u2 * (1.0 - u) * (1.0 - u),
        60.0 * u * (1.0 - u) * (1.0 - 2.0 * u),
    )
}

/// One piece of a flight-test reference; every piece starts and ends at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Segment {
    /// Straight line from `from` to `to`.
    Move {
        from: Vector3<f64>,
        to: Vector3<f64>,
        duration_s: f64,
    },
    /// Helix around `center` (x, y) starting at angle `start_rad`, climbing `z_from -> z_to`.
    Helix {
        center: Vector3<f64>,
        radius_m: f64,
        turns: f64,
        start_rad: f64,
        z_from: f64,
        z_to: f64,
        duration_s: f64,
    },
    /// Figure eight (lemniscate of Gerono) `x = c + a sin th`, `y = c + (a/2) sin 2th` at height `z`.
    Eight {
        center: Vector3<f64>,
        half_width_m: f64,
        loops: f64,
        duration_s: f64,
    },
    Hold {
        at: Vector3<f64>,
        duration_s: f64,
    },
}

impl Segment {
    fn duration_s(&self) -> f64 {
        match self {
            Segment::Move { duration_s, .. }
            | Segment::Helix { duration_s, .. }
            | Segment::Eight { duration_s, .. }
            | Segment::Hold { duration_s, .. } => *duration_s,
        }
    }

    /// Position, velocity, acceleration at local time `t` in `[0, duration]`.
    fn sample(&self, t: f64) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
        let dur = self.duration_s();
        let (s, ds, dds) = quintic(t / dur);
        let (ds, dds) = (ds / dur, dds / (dur * dur));
        match *self {
            Segment::Move { from, to, .. } => {
                let d = to - from;
                (from + d * s, d * ds, d * dds)
            }
            Segment::Helix { center, radius_m: r, turns, start_rad, z_from, z_to, .. } => {
                let span = TAU * turns;
                let (th, w, al) = (start_rad + span * s, span * ds, span * dds);
                let (sn, cs) = th.sin_cos();
                let dz = z_to - z_from;
                (
                    Vector3::new(center[0] + r * cs, center[1] + r * sn, z_from + dz * s),
                    Vector3::new(-r * sn * w, r * cs * w, dz * ds),
                    Vector3::new(-r * (cs * w * w + sn * al), r * (-sn * w * w + cs * al), dz * dds),
                )
            }
            Segment::Eight { center, half_width_m: a, loops, .. } => {
                let span = TAU * loops;
                let (th, w, al) = (span * s, span * ds, span * dds);
                let (s1, c1) = th.sin_cos();
                let (s2, c2) = (2.0 * th).sin_cos();
                let b = 0.5 * a;
                (
                    Vector3::new(center[0] + a * s1, center[1] + b * s2, center[2]),
                    Vector3::new(a * c1 * w, 2.0 * b * c2 * w, 0.0),
                    Vector3::new(a * (-s1 * w * w + c1 * al), 2.0 * b * (-2.0 * s2 * w * w + c2 * al), 0.0),
                )
            }
            Segment::Hold { at, .. } => (at, Vector3::zeros(), Vector3::zeros()),
        }
    }
}

/// A leader reference `(p_Ld, v_Ld, a_Ld, psi_Ld)` as a function of time.
#[derive(Debug, Clone, PartialEq)]
pub enum Reference {
    Circle(Circle),
    Segments { segments: Vec<Segment>, psi_rad: f64 },
}

impl Reference {
    pub fn sample(&self, t_s: f64) -> Target {
        match self {
            Reference::Circle(c) => {
                let (s, co) = (c.omega_rad_s * t_s).sin_cos();
                let (r, w) = (c.radius_m, c.omega_rad_s);
                Target {
                    p: Vector3::new(r * co, r * s, c.z0_m + c.climb_mps * t_s),
                    v: Vector3::new(-r * w * s, r * w * co, c.climb_mps),
                    a: Vector3::new(-r * w * w * co, -r * w * w * s, 0.0),
                    psi_rad: c.psi_rad,
                }
            }
            Reference::Segments { segments, psi_rad } => {
                let mut start = 0.0;
                for seg in segments {
                    let end = start + seg.duration_s();
                    if t_s < end {
                        let (p, v, a) = seg.sample(t_s - start);
                        return Target { p, v, a, psi_rad: *psi_rad };
                    }
                    start = end;
                }
                // After the last segment: hold where it ended.
                let p = segments.last().map_or_else(Vector3::zeros, |s| s.sample(s.duration_s()).0);
                Target::hold(p, *psi_rad)
            }
        }
    }

    /// A chain of straight legs through `points` (the first is the start), each leg timed so
    /// its peak speed is `cruise_mps` (a minimum-jerk leg peaks at 15/8 of its mean speed),
    /// with 2 s at rest at the start.
    pub fn through_waypoints(
        points: &[Vector3<f64>],
        cruise_mps: f64,
        psi_rad: f64,
    ) -> Result<Self, WaypointError> {
        if points.len() < 2 {
            return Err(WaypointError::TooFew(points.len()));
        }
        if let Some(i) = points.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(WaypointError::NotFinite(i));
        }
        if !(cruise_mps.is_finite() && cruise_mps > 0.0 && cruise_mps <= MAX_CRUISE_MPS) {
            return Err(WaypointError::Speed(cruise_mps));
        }
        if !psi_rad.is_finite() {
            return Err(WaypointError::Heading(psi_rad));
        }
        let mut segments = vec![Segment::Hold { at: points[0], duration_s: 2.0 }];
        for w in points.windows(2) {
            let length = (w[1] - w[0]).norm();
            segments.push(Segment::Move {
                from: w[0],
                to: w[1],
                duration_s: (1.875 * length / cruise_mps).max(0.5),
            });
        }
        Ok(Reference::Segments { segments, psi_rad })
    }

    /// Total length of a segment chain (None for the open-ended circle).
    pub fn natural_duration_s(&self) -> Option<f64> {
        match self {
            Reference::Circle(_) => None,
            Reference::Segments { segments, .. } => Some(segments.iter().map(Segment::duration_s).sum()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn check_derivatives(r: &Reference, t_end: f64) {
        let h = 1e-5;
        let mut t = 0.013;
        while t < t_end {
            let (a, b, c) = (r.sample(t - h), r.sample(t), r.sample(t + h));
            assert_relative_eq!((c.p - a.p) / (2.0 * h), b.v, epsilon = 1e-6);
            assert_relative_eq!((c.v - a.v) / (2.0 * h), b.a, epsilon = 1e-5);
            t += 0.37;
        }
    }

    #[test]
    fn paths_and_flight_tests_are_consistent_twice_differentiable() {
        let c = Reference::Circle(Circle {
            radius_m: 4.0,
            omega_rad_s: std::f64::consts::PI / 40.0,
            z0_m: 1.0,
            climb_mps: 0.1,
            psi_rad: 0.5,
        });
        check_derivatives(&c, 20.0);
        for name in ["square", "helix", "eight"] {
            let r = crate::scenario::Scenario::named(name).expect("known").reference;
            let end = r.natural_duration_s().expect("segments");
            check_derivatives(&r, end);
            // Joints are at rest: velocity continuous through every boundary.
            if let Reference::Segments { segments, .. } = &r {
                let mut t = 0.0;
                for s in segments {
                    t += s.duration_s();
                    assert!(r.sample(t - 1e-9).v.norm() < 1e-6 && r.sample(t + 1e-9).v.norm() < 1e-6);
                }
            }
        }
    }

    #[test]
    fn waypoints_are_visited_in_order_and_validated() {
        let pts = [Vector3::new(0.0, 0.0, 1.0), Vector3::new(2.0, 0.0, 1.0), Vector3::new(2.0, 2.0, 2.0)];
        let r = Reference::through_waypoints(&pts, 1.0, 0.3).expect("valid");
        check_derivatives(&r, r.natural_duration_s().expect("finite"));
        let end = r.natural_duration_s().expect("finite");
        assert_relative_eq!(r.sample(end + 1.0).p, pts[2]);
        assert_relative_eq!(r.sample(2.0 + 1.875 * 2.0).p, pts[1], epsilon = 1e-12);
        let peak = (0..2000).map(|i| r.sample(2.0 + i as f64 * 0.002).v.norm()).fold(0.0, f64::max);
        assert!((peak - 1.0).abs() < 1e-3, "peak speed {peak}");
        assert_eq!(Reference::through_waypoints(&pts[..1], 1.0, 0.0), Err(WaypointError::TooFew(1)));
        assert!(Reference::through_waypoints(&pts, 0.0, 0.0).is_err());
        assert!(Reference::through_waypoints(&[pts[0], Vector3::new(f64::NAN, 0.0, 0.0)], 1.0, 0.0).is_err());
    }

    #[test]
    fn circle_starts_where_the_paper_says() {
        let c = Reference::Circle(Circle {
            radius_m: 2.0,
            omega_rad_s: std::f64::consts::PI / 80.0,
            z0_m: 1.0,
            climb_mps: 0.1,
            psi_rad: 0.0,
        });
        assert_relative_eq!(c.sample(0.0).p, Vector3::new(2.0, 0.0, 1.0));
        assert_relative_eq!(c.sample(40.0).p, Vector3::new(0.0, 2.0, 5.0), epsilon = 1e-12);
    }
}
