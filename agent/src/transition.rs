//! A formation transition on the agent's side ([`wire::Transition`]): after a reform or a
//! re-election the agent does not jump to its new slot but moves its offset `delta` there on
//! the coordinator's minimum-jerk profile, from the step at which it took the assignment. The
//! coordinator plans every member's move on one common profile (`coordinator::transition`), so
//! nobody crosses another at full authority.
//!
//! - follower: `delta(t)` to the new leader, towards the assignment's geometry; target
//!   `p_L - Rz(psi_L) delta(t)` with the derivatives of both (SPEC section 3 with a moving
//!   `delta`);
//! - leader: `delta(t)` from its reference, towards zero; target `p_ref - Rz(psi_ref) delta(t)`
//!   (the reference's yaw rate is left out of the feedforward: the paths turn slowly).
//!
//! Once the transition is over the targets are exactly those without it, so a run after a
//! reform settles on the same flight as one that started in the new formation.

use control::{Geometry, LeaderSample, Target};
use nalgebra::Vector3;

/// A transition being flown: the coordinator's move and the step it started at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Active {
    pub transition: wire::Transition,
    pub start_k: u64,
}

impl Active {
    /// `delta`, `delta'`, `delta''` at step `k` towards `to`; `None` once the move is over.
    fn delta(&self, to: Vector3<f64>, k: u64, dt_s: f64) -> Option<[Vector3<f64>; 3]> {
        let elapsed_s = k.saturating_sub(self.start_k) as f64 * dt_s;
        if elapsed_s >= self.transition.duration_s {
            return None;
        }
        Some(self.transition.delta_at(to.into(), elapsed_s).map(Vector3::from))
    }

    /// Whether the move is over at step `k`.
    pub fn is_over(&self, k: u64, dt_s: f64) -> bool {
        k.saturating_sub(self.start_k) as f64 * dt_s >= self.transition.duration_s
    }
}

/// `Rz(psi) x` and `Rz'(psi) x` (the derivative of `Rz` by `psi`).
fn rotate(psi_rad: f64, x: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let (s, c) = psi_rad.sin_cos();
    (
        Vector3::new(c * x[0] - s * x[1], s * x[0] + c * x[1], x[2]),
        Vector3::new(-s * x[0] - c * x[1], c * x[0] - s * x[1], 0.0),
    )
}

/// The follower's target at step `k`, or `None` when no transition is under way (then the
/// plain `control::follower_target` applies).
pub fn follower_target(
    active: Option<&Active>,
    geometry: &Geometry,
    leader: &LeaderSample,
    k: u64,
    dt_s: f64,
) -> Option<Target> {
    let [delta, rate, accel] = active?.delta(geometry.delta(), k, dt_s)?;
    let w = leader.psi_rate_rad_s;
    let (rz, rz1) = rotate(leader.psi_rad, &delta);
    let (rz_rate, rz1_rate) = rotate(leader.psi_rad, &rate);
    let (rz_accel, _) = rotate(leader.psi_rad, &accel);
    // Rz'' x = -(Rz x) in x and y.
    let rz2 = Vector3::new(-rz[0], -rz[1], 0.0);
    Some(Target {
        p: leader.p - rz,
        v: leader.v - rz1 * w - rz_rate,
        a: leader.a - rz1 * leader.psi_acc_rad_s2 - rz2 * (w * w) - rz1_rate * (2.0 * w) - rz_accel,
        psi_rad: leader.psi_rad,
    })
}

/// The leader's target at step `k` from its reference target.
pub fn leader_target(active: Option<&Active>, reference: Target, k: u64, dt_s: f64) -> Target {
    let Some([delta, rate, accel]) = active.and_then(|a| a.delta(Vector3::zeros(), k, dt_s)) else {
        return reference;
    };
    let psi = reference.psi_rad;
    Target {
        p: reference.p - rotate(psi, &delta).0,
        v: reference.v - rotate(psi, &rate).0,
        a: reference.a - rotate(psi, &accel).0,
        psi_rad: psi,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leader() -> LeaderSample {
        LeaderSample {
            p: Vector3::new(1.0, 2.0, 3.0),
            v: Vector3::new(0.5, 0.0, 0.0),
            a: Vector3::zeros(),
            psi_rad: 0.3,
            psi_rate_rad_s: 0.1,
            psi_acc_rad_s2: 0.0,
        }
    }

    fn geometry() -> Geometry {
        Geometry { d_m: 2.0, rho_rad: 0.0, sigma_rad: 0.5 }
    }

    #[test]
    fn a_follower_starts_where_it_was_and_ends_on_its_geometry() {
        let from = [-1.0, 1.0, 0.0];
        let a = Active { transition: wire::Transition { from_delta_m: from, duration_s: 2.0 }, start_k: 100 };
        let at_start = follower_target(Some(&a), &geometry(), &leader(), 100, 1e-3).expect("moving");
        let start = Geometry::from_offset(-Vector3::from(from));
        assert!((at_start.p - control::follower_target(&start, &leader()).p).norm() < 1e-12);
        assert!((at_start.v - control::follower_target(&start, &leader()).v).norm() < 1e-12, "at rest");
        let near_end = follower_target(Some(&a), &geometry(), &leader(), 2099, 1e-3).expect("moving");
        assert!((near_end.p - control::follower_target(&geometry(), &leader()).p).norm() < 1e-6);
        assert_eq!(follower_target(Some(&a), &geometry(), &leader(), 2100, 1e-3), None, "over");
        assert!(a.is_over(2100, 1e-3) && !a.is_over(2099, 1e-3));
        assert_eq!(follower_target(None, &geometry(), &leader(), 100, 1e-3), None);
    }

    #[test]
    fn the_velocity_feedforward_is_the_derivative_of_the_position() {
        let a = Active {
            transition: wire::Transition { from_delta_m: [-1.0, 1.0, 0.5], duration_s: 2.0 },
            start_k: 0,
        };
        // A leader turning at constant rate and moving: the sample at each instant.
        let at = |t: f64| {
            let mut l = leader();
            l.p += l.v * t;
            l.psi_rad += l.psi_rate_rad_s * t;
            l
        };
        let dt = 1e-3;
        let (k, h) = (700u64, 1e-3);
        let p = |k: u64| follower_target(Some(&a), &geometry(), &at(k as f64 * dt), k, dt).expect("moving").p;
        let numeric = (p(k + 1) - p(k - 1)) / (2.0 * h);
        let target = follower_target(Some(&a), &geometry(), &at(k as f64 * dt), k, dt).expect("moving");
        assert!((numeric - target.v).norm() < 1e-5, "{numeric} vs {}", target.v);
        let lead = |k: u64| {
            let r = Target::hold(Vector3::new(0.0, 0.0, 1.0), 0.4);
            leader_target(Some(&a), r, k, dt).p
        };
        let numeric = (lead(k + 1) - lead(k - 1)) / (2.0 * h);
        let r = Target::hold(Vector3::new(0.0, 0.0, 1.0), 0.4);
        assert!((numeric - leader_target(Some(&a), r, k, dt).v).norm() < 1e-5);
        assert_eq!(leader_target(Some(&a), r, 2000, dt), r, "the reference itself once over");
    }
}
