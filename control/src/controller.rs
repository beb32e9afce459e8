//! The two translational laws and the controller that runs one of them.
//!
//! - H-infinity (MODEL.md section 5): `a = a_d + g e + K_p p~ + K_v v~`.
//! - Integral backstepping (MODEL.md section 6), per axis with `e1 = p~`, `xi = int e1`,
//!   `e2 = v~ + b e1 + k xi`: `a = a_d + (1 - b^2 + k) e1 + (b + c) e2 - b k xi + g e`.
//!
//! Both continue through the cascade and attitude law of [`crate::cascade`].

use crate::cascade::{attitude_error, attitude_torque, thrust_and_tilt};
use crate::{AttitudeGains, HinfGains, IbsGains};
use nalgebra::Vector3;
use plant::{Command, EulerTrig, State, VehicleParams};
use serde::{Deserialize, Serialize};

/// What a vehicle is asked to track at one instant: position, velocity, acceleration, heading.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Target {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub a: Vector3<f64>,
    pub psi_rad: f64,
}

impl Target {
    /// Hover at `p` with heading `psi`.
    pub fn hold(p: Vector3<f64>, psi_rad: f64) -> Self {
        Self { p, v: Vector3::zeros(), a: Vector3::zeros(), psi_rad }
    }
}

/// The controller's own (nominal) model of the vehicle; model error is the difference between
/// this and the plant's true parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NominalModel {
    pub mass_kg: f64,
    pub gravity_mps2: f64,
    pub rotor_inertia_kg_m2: f64,
}

impl From<&VehicleParams> for NominalModel {
    fn from(p: &VehicleParams) -> Self {
        Self { mass_kg: p.mass_kg, gravity_mps2: p.gravity_mps2, rotor_inertia_kg_m2: p.rotor_inertia_kg_m2 }
    }
}

/// The translational law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Law {
    Hinf(HinfGains),
    Ibs(IbsGains),
}

/// Everything one control update computed, for the plant, the log and the metrics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput {
    pub command: Command,
    /// Desired specific-thrust vector `a` (desired acceleration + g e).
    pub specific_thrust: Vector3<f64>,
    pub zeta_d: Vector3<f64>,
    pub p_err: Vector3<f64>,
    pub v_err: Vector3<f64>,
    pub zeta_err: Vector3<f64>,
}

/// A controller at a fixed control period. Its only state is the IBS integral.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    pub law: Law,
    pub attitude: AttitudeGains,
    pub model: NominalModel,
    /// Control period, also the step of the IBS forward-Euler integral.
    pub dt_s: f64,
    integral: Vector3<f64>,
}

impl Controller {
    pub fn new(law: Law, attitude: AttitudeGains, model: NominalModel, dt_s: f64) -> Self {
        Self { law, attitude, model, dt_s, integral: Vector3::zeros() }
    }

    /// The IBS integral `xi` (zero for H-infinity).
    pub fn integral(&self) -> Vector3<f64> {
        self.integral
    }

    /// Forgets the integral, for instance when the target jumps to a new leader.
    pub fn reset(&mut self) {
        self.integral = Vector3::zeros();
    }

    /// One control update on the measured state `x` with the rotor residual the rotors spin at.
    #[inline]
    pub fn update(&mut self, x: &State, target: &Target, omega_r_rad_s: f64) -> ControlOutput {
        self.update_with(x, &EulerTrig::of(&x.zeta), target, omega_r_rad_s)
    }

    /// [`Controller::update`] with the trig of `x.zeta` supplied (shared with the plant step).
    #[inline]
    pub fn update_with(
        &mut self,
        x: &State,
        trig: &EulerTrig,
        target: &Target,
        omega_r_rad_s: f64,
    ) -> ControlOutput {
        let p_err = target.p - x.p;
        let v_err = target.v - x.v;
        let g = self.model.gravity_mps2;
        let mut a = match &self.law {
            Law::Hinf(k) => target.a + k.k_p.component_mul(&p_err) + k.k_v.component_mul(&v_err),
            Law::Ibs(k) => {
                let xi = self.integral;
                let e2 = v_err + k.b.component_mul(&p_err) + k.k.component_mul(&xi);
                let one = Vector3::repeat(1.0);
                // Forward Euler: xi_{k+1} = xi_k + dt e1_k, used from the next update on.
                self.integral += p_err * self.dt_s;
                target.a
                    + (one - k.b.component_mul(&k.b) + k.k).component_mul(&p_err)
                    + (k.b + k.c).component_mul(&e2)
                    - k.b.component_mul(&k.k).component_mul(&xi)
            }
        };
        a[2] += g;

        let (sp, cp) = (trig.sin[2], trig.cos[2]);
        let cos_tilt = trig.cos[0] * trig.cos[1];
        let tt = thrust_and_tilt(&a, self.model.mass_kg, g, cos_tilt, sp, cp);
        let zeta_d = Vector3::new(tt.phi_d_rad, tt.theta_d_rad, target.psi_rad);
        let zeta_err = attitude_error(&zeta_d, &x.zeta);
        let torque_nm =
            attitude_torque(&self.attitude, &zeta_err, &x.eta, omega_r_rad_s, self.model.rotor_inertia_kg_m2);
        ControlOutput {
            command: Command { thrust_n: tt.thrust_n, torque_nm },
            specific_thrust: a,
            zeta_d,
            p_err,
            v_err,
            zeta_err,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::HinfDesign;
    use approx::assert_relative_eq;

    fn controllers() -> [Controller; 2] {
        let p = VehicleParams::TABLE_I;
        let g = HinfDesign::default().design(&p.inertia_kg_m2).expect("valid");
        [
            Controller::new(Law::Hinf(g), g.attitude(), (&p).into(), 1e-3),
            Controller::new(Law::Ibs(IbsGains::default()), g.attitude(), (&p).into(), 1e-3),
        ]
    }

    #[test]
    fn zero_error_gives_hover() {
        for mut c in controllers() {
            let x = State::at_rest(Vector3::new(1.0, 2.0, 3.0), 0.2);
            let out = c.update(&x, &Target::hold(x.p, 0.2), 0.0);
            assert_relative_eq!(out.command.thrust_n, 4.905, epsilon = 1e-12);
            assert_relative_eq!(out.command.torque_nm, Vector3::zeros(), epsilon = 1e-15);
        }
    }

    #[test]
    fn ibs_law_matches_hand_computation() {
        let [_, mut c] = controllers();
        let x = State::at_rest(Vector3::zeros(), 0.0);
        let target = Target { p: Vector3::new(0.0, 0.0, 0.1), ..Target::default() };
        let first = c.update(&x, &target, 0.0);
        // xi = 0: a_z = (1 - 4 + 1) 0.1 + 4 (0 + 2 * 0.1) + g = 0.6 + g.
        assert_relative_eq!(first.specific_thrust[2], 0.6 + 9.81, epsilon = 1e-12);
        assert_relative_eq!(c.integral()[2], 1e-4, epsilon = 1e-18);
        let second = c.update(&x, &target, 0.0);
        // xi = 1e-4: e2 = 0.2 + 1e-4; a_z = -0.2 + 4 e2 - 2 * 1e-4 + g.
        assert_relative_eq!(
            second.specific_thrust[2],
            -0.2 + 4.0 * (0.2 + 1e-4) - 2e-4 + 9.81,
            epsilon = 1e-12
        );
    }

    #[test]
    fn hinf_law_matches_hand_computation() {
        let [mut c, _] = controllers();
        let x = State { v: Vector3::new(0.1, 0.0, 0.0), ..State::default() };
        let target =
            Target { p: Vector3::new(0.2, 0.0, 0.0), a: Vector3::new(0.0, 0.5, 0.0), ..Target::default() };
        let out = c.update(&x, &target, 0.0);
        assert_relative_eq!(
            out.specific_thrust,
            Vector3::new(4.0 * 0.2 - 4.0 * 0.1, 0.5, 9.81),
            epsilon = 1e-12
        );
    }
}
