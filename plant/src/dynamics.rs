//! Equations of motion (MODEL.md section 1) and the classical RK4 step (section 2).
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

/// Sines and cosines of the Euler angles, computed once per step and carried through the
/// RK4 stages by angle addition (the stages move the angles by `h * eta`, a few milliradians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerTrig {
    pub sin: Vector3<f64>,
    pub cos: Vector3<f64>,
}

/// Above this shift the stage falls back to [`crate::trig::sin_cos`]; below it the series below are exact to
/// well under one ulp (the first omitted term is `x^9/9!` resp. `x^10/10!`).
const SMALL_ANGLE_RAD: f64 = 0.05;

/// Below this shift two fewer terms suffice: the first omitted relative term, `x^6/7!` for
/// the sine and `x^6/6!` for the cosine, is under 1e-19 at 2e-3 rad.
const TINY_ANGLE_RAD: f64 = 2e-3;

#[inline]
fn small_sin_cos(x: f64) -> (f64, f64) {
    let x2 = x * x;
    if x.abs() < TINY_ANGLE_RAD {
        let s = x * (1.0 - x2 * (1.0 / 6.0) * (1.0 - x2 * (1.0 / 20.0)));
        let c = 1.0 - x2 * 0.5 * (1.0 - x2 * (1.0 / 12.0));
        return (s, c);
    }
    let s = x
        * (1.0
            - x2 * (1.0 / 6.0)
                * (1.0 - x2 * (1.0 / 20.0) * (1.0 - x2 * (1.0 / 42.0) * (1.0 - x2 * (1.0 / 72.0)))));
    let c =
        1.0 - x2 * 0.5 * (1.0 - x2 * (1.0 / 12.0) * (1.0 - x2 * (1.0 / 30.0) * (1.0 - x2 * (1.0 / 56.0))));
    (s, c)
}

impl EulerTrig {
    #[inline]
    pub fn of(zeta: &Vector3<f64>) -> Self {
        let (s, c) = crate::trig::sin_cos_lanes(&[zeta[0], zeta[1], zeta[2]]);
        Self { sin: Vector3::from(s), cos: Vector3::from(c) }
    }

    /// The trig of `zeta + delta` from the trig of `zeta`.
    #[inline]
    pub fn shifted(&self, zeta: &Vector3<f64>, delta: &Vector3<f64>) -> Self {
        if delta.amax() > SMALL_ANGLE_RAD {
            return Self::of(&(zeta + delta));
        }
        let mut out = *self;
        for i in 0..3 {
            let (sd, cd) = small_sin_cos(delta[i]);
            out.sin[i] = self.sin[i] * cd + self.cos[i] * sd;
            out.cos[i] = self.cos[i] * cd - self.sin[i] * sd;
        }
        out
    }
}

/// State derivative under an actuation and a disturbance that are both held constant.
#[inline]
pub fn derivative(x: &State, act: &Actuation, dist: &Disturbance, params: &VehicleParams) -> StateDot {
    derivative_with(x, &EulerTrig::of(&x.zeta), act, dist, params)
}

/// [`derivative`] with the sines and cosines of `x.zeta` supplied.
#[inline]
pub fn derivative_with(
    x: &State,
    trig: &EulerTrig,
    act: &Actuation,
    dist: &Disturbance,
    params: &VehicleParams,
) -> StateDot {
    derivative_fast(x, trig, act, dist, &Inverses::of(params), params)
}

/// Reciprocals of the mass and inertia, computed once per step: the four RK4 stages would
/// otherwise spend most of their time dividing.
#[derive(Debug, Clone, Copy)]
struct Inverses {
    mass: f64,
    inertia: Vector3<f64>,
}

impl Inverses {
    #[inline]
    fn of(params: &VehicleParams) -> Self {
        Self { mass: 1.0 / params.mass_kg, inertia: params.inertia_kg_m2.map(|j| 1.0 / j) }
    }
}

#[inline]
fn derivative_fast(
    x: &State,
    trig: &EulerTrig,
    act: &Actuation,
    dist: &Disturbance,
    inv: &Inverses,
    params: &VehicleParams,
) -> StateDot {
    let (s, c) = (&trig.sin, &trig.cos);
    let dir = thrust_direction(s[0], c[0], s[1], c[1], s[2], c[2]);
    let mut v_dot = (dir * act.thrust_n + dist.force_n) * inv.mass;
    v_dot[2] -= params.gravity_mps2;

    let j = &params.inertia_kg_m2;
    let eta = &x.eta;
    let j_eta = j.component_mul(eta);
    let rhs = act.torque_nm
        - eta.cross(&j_eta)
        - gyroscopic_torque(eta, act.omega_r_rad_s, params.rotor_inertia_kg_m2)
        + dist.torque_nm;
    StateDot { p: x.v, v: v_dot, zeta: x.eta, eta: rhs.component_mul(&inv.inertia) }
}

/// One classical RK4 step of length `dt_s` with actuation and disturbance zero-order held.
/// Returns the new state and the derivative at the start of the step (the acceleration an IMU
/// would report at `t_k`), which callers publish without recomputing it.
#[inline]
pub fn rk4_step(
    x: &State,
    act: &Actuation,
    dist: &Disturbance,
    params: &VehicleParams,
    dt_s: f64,
) -> (State, StateDot) {
    rk4_step_with(x, &EulerTrig::of(&x.zeta), act, dist, params, dt_s)
}

/// [`rk4_step`] with the trig of `x.zeta` supplied (the controller already computed it).
#[inline]
pub fn rk4_step_with(
    x: &State,
    trig: &EulerTrig,
    act: &Actuation,
    dist: &Disturbance,
    params: &VehicleParams,
    dt_s: f64,
) -> (State, StateDot) {
    let trig = *trig;
    let inv = Inverses::of(params);
    let stage = |d: &StateDot, h: f64| {
        let next = x.advanced(d, h);
        let t = trig.shifted(&x.zeta, &(d.zeta * h));
        derivative_fast(&next, &t, act, dist, &inv, params)
    };
    let k1 = derivative_fast(x, &trig, act, dist, &inv, params);
    let k2 = stage(&k1, 0.5 * dt_s);
    let k3 = stage(&k2, 0.5 * dt_s);
    let k4 = stage(&k3, dt_s);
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
        let dist =
            Disturbance { force_n: Vector3::new(0.3, -0.2, 0.1), torque_nm: Vector3::new(1e-4, 0.0, -2e-4) };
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
    fn shifted_trig_matches_the_trig_of_the_sum_to_an_ulp() {
        let zeta = Vector3::new(0.3, -1.2, 2.9);
        let base = EulerTrig::of(&zeta);
        for d in [1e-9, -3e-4, 1.9e-3, 2e-3, -0.049, 0.049, 0.2] {
            let delta = Vector3::new(d, -d, 0.5 * d);
            let got = base.shifted(&zeta, &delta);
            let want = EulerTrig::of(&(zeta + delta));
            for i in 0..3 {
                assert!((got.sin[i] - want.sin[i]).abs() <= 4.0 * f64::EPSILON, "sin {i} d={d}");
                assert!((got.cos[i] - want.cos[i]).abs() <= 4.0 * f64::EPSILON, "cos {i} d={d}");
            }
        }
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
        let act = Actuation {
            thrust_n: 0.0,
            torque_nm: Vector3::new(0.01, 0.02, 0.03),
            omega_r_rad_s: 12.0,
            rotor_rad_s: [0.0; 4],
        };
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
