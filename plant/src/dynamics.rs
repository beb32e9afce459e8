//! Equations of motion (SPEC section 1) and the classical RK4 step (section 2).
//!
//! ```text
//! p'    = v
//! v'    = -g e + (f/m) R(zeta) e + d_v / m
//! zeta' = eta
//! J eta' = tau - eta x (J eta) - G(eta) + d_eta,   G(eta) = J_r Omega_r [theta', -phi', 0]
//! ```

use crate::{rotation::thrust_direction, Actuation, Disturbance, State, StateDot, VehicleParams};
use nalgebra::Vector3;

/// Gyroscopic torque `G(eta) = J_r Omega_r [theta', -phi', 0]`.
#[inline]
pub fn gyroscopic_torque(eta: &Vector3<f64>, omega_r_rad_s: f64, rotor_inertia_kg_m2: f64) -> Vector3<f64> {
    let k = rotor_inertia_kg_m2 * omega_r_rad_s;
    Vector3::new(k * eta[1], -k * eta[0], 0.0)
}

/// State derivative under an actuation and a disturbance that are both held constant.
#[inline]
pub fn derivative(x: &State, act: &Actuation, dist: &Disturbance, params: &VehicleParams) -> StateDot {
    let (sf, cf) = x.zeta[0].sin_cos();
    let (st, ct) = x.zeta[1].sin_cos();
    let (sp, cp) = x.zeta[2].sin_cos();
    let m = params.mass_kg;
    let dir = thrust_direction(sf, cf, st, ct, sp, cp);
    let mut v_dot = dir * (act.thrust_n / m) + dist.force_n / m;
    v_dot[2] -= params.gravity_mps2;

    let j = &params.inertia_kg_m2;
    let eta = &x.eta;
    let j_eta = j.component_mul(eta);
    let rhs = act.torque_nm - eta.cross(&j_eta) - gyroscopic_torque(eta, act.omega_r_rad_s, params.rotor_inertia_kg_m2)
        + dist.torque_nm;
    let eta_dot = rhs.component_div(j);
    StateDot { p: x.v, v: v_dot, zeta: x.eta, eta: eta_dot }
}

/// One classical RK4 step of length `dt_s` with actuation and disturbance zero-order held.
/// Returns the new state and the derivative at the start of the step (the acceleration an IMU
/// would report at `t_k`), which callers publish without recomputing it.
#[inline]
pub fn rk4_step(x: &State, act: &Actuation, dist: &Disturbance, params: &VehicleParams, dt_s: f64) -> (State, StateDot) {
    let k1 = derivative(x, act, dist, params);
    let k2 = derivative(&x.advanced(&k1, 0.5 * dt_s), act, dist, params);
    let k3 = derivative(&x.advanced(&k2, 0.5 * dt_s), act, dist, params);
    let k4 = derivative(&x.advanced(&k3, dt_s), act, dist, params);
    let w = dt_s / 6.0;
    let next = State {
        p: x.p + (k1.p + (k2.p + k3.p) * 2.0 + k4.p) * w,
        v: x.v + (k1.v + (k2.v + k3.v) * 2.0 + k4.v) * w,
        zeta: x.zeta + (k1.zeta + (k2.zeta + k3.zeta) * 2.0 + k4.zeta) * w,
        eta: x.eta + (k1.eta + (k2.eta + k3.eta) * 2.0 + k4.eta) * w,
    };
    (next, k1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{mix, Command};

    fn hover(params: &VehicleParams) -> Actuation {
        mix(&Command { thrust_n: params.hover_thrust_n(), torque_nm: Vector3::zeros() }, params)
    }

    #[test]
    fn hover_equilibrium_stays_put_for_60_s() {
        let params = VehicleParams::TABLE_I;
        let act = hover(&params);
        let start = State::at_rest(Vector3::new(1.0, -2.0, 3.0), 0.4);
        let mut x = start;
        for _ in 0..60_000 {
            x = rk4_step(&x, &act, &Disturbance::default(), &params, 1e-3).0;
        }
        assert!((x.p - start.p).norm() < 1e-9, "drifted to {:?}", x.p);
        assert!(x.v.norm() < 1e-10 && x.eta.norm() < 1e-12);
        assert!((x.zeta - start.zeta).norm() < 1e-12);
    }

    /// Integrate a tumbling, accelerating vehicle for 2 s with step `dt`.
    fn integrate(dt: f64) -> State {
        let params = VehicleParams::TABLE_I;
        let act = mix(&Command { thrust_n: 6.0, torque_nm: Vector3::new(2e-3, -1e-3, 5e-4) }, &params);
        let dist = Disturbance { force_n: Vector3::new(0.3, -0.2, 0.1), torque_nm: Vector3::new(1e-4, 0.0, -2e-4) };
        let mut x = State { eta: Vector3::new(0.5, -0.3, 0.8), ..State::default() };
        let n = (2.0 / dt).round() as usize;
        for _ in 0..n {
            x = rk4_step(&x, &act, &dist, &params, dt).0;
        }
        x
    }

    fn distance(a: &State, b: &State) -> f64 {
        a.to_array().iter().zip(b.to_array()).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt()
    }

    #[test]
    fn rk4_is_fourth_order() {
        let reference = integrate(1.0 / 6400.0);
        let coarse = distance(&integrate(0.02), &reference);
        let fine = distance(&integrate(0.01), &reference);
        let ratio = coarse / fine;
        assert!((13.0..19.0).contains(&ratio), "error ratio {ratio} (coarse {coarse:e}, fine {fine:e})");
    }

    #[test]
    fn gyroscopic_torque_matches_component_form() {
        let eta = Vector3::new(0.2, -0.4, 0.1);
        let g = gyroscopic_torque(&eta, 30.0, 4.4e-5);
        assert_eq!(g, Vector3::new(4.4e-5 * 30.0 * -0.4, -4.4e-5 * 30.0 * 0.2, 0.0));
    }

    #[test]
    fn rotational_dynamics_match_component_form() {
        let params = VehicleParams::TABLE_I;
        let act = Actuation { thrust_n: 0.0, torque_nm: Vector3::new(0.01, 0.02, 0.03), omega_r_rad_s: 12.0, rotor_rad_s: [0.0; 4] };
        let x = State { eta: Vector3::new(0.3, -0.5, 0.7), ..State::default() };
        let d = derivative(&x, &act, &Disturbance::default(), &params).eta;
        let j = params.inertia_kg_m2;
        let (pd, td, sd) = (x.eta[0], x.eta[1], x.eta[2]);
        let jr = params.rotor_inertia_kg_m2 * 12.0;
        let want = Vector3::new(
            (0.01 + (j[1] - j[2]) * td * sd - jr * td) / j[0],
            (0.02 + (j[2] - j[0]) * pd * sd + jr * pd) / j[1],
            (0.03 + (j[0] - j[1]) * pd * td) / j[2],
        );
        assert!((d - want).norm() < 1e-12, "{d:?} vs {want:?}");
    }
}
