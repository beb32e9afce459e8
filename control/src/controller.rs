//! The translational laws and the controller that runs one of them.
//!
//! - H-infinity (MODEL.md section 5): `a = a_d + g e + K_p p~ + K_v v~`.
//! - Integral backstepping (MODEL.md section 6), per axis with `e1 = p~`, `xi = int e1`,
//!   `e2 = v~ + b e1 + k xi`: `a = a_d + (1 - b^2 + k) e1 + (b + c) e2 - b k xi + g e`.
//!   The protected law integrates an axis only while no limit of the cascade cuts the demand
//!   the integral would raise (conditional integration); the unprotected law is the paper's.
//! - hinf-i ([`crate::hinf_i`]): `a = a_d + g e + K_p p~ + K_v v~ - delta^`, flown through the
//!   cascade for the estimated mass `m^ / beta^`, with a bounded attitude-rate feedforward
//!   ([`crate::hinf_i::attitude_rate_feedforward`]); its follower bounds the leader's yaw
//!   acceleration ([`Law::leader_sample`]).
//!
//! All continue through the cascade and attitude law of [`crate::cascade`].

use crate::cascade::{attitude_error, attitude_torque, thrust_and_tilt};
use crate::hinf_i::{attitude_rate_feedforward, torque_within_rotors, DisturbanceObserver, HinfIGains};
use crate::{AttitudeGains, HinfGains, IbsGains, LeaderSample};
use nalgebra::Vector3;
use plant::{Command, EulerTrig, State, VehicleParams};
use serde::{Deserialize, Serialize};

/// The largest leader yaw acceleration a hinf-i follower feeds forward [rad/s^2]. Every leader
/// reference holds its heading, so the reference asks for none: what the leader's yaw does
/// beyond that is its answer to disturbances (the attitude sinusoid gives up to 1.7 rad/s^2, a
/// rotor clipped at zero speed tens). 0.5 rad/s^2 through the study's largest lever arm (3 m)
/// is 1.5 m/s^2, about 0.15 rad of tilt, a fifth of the 0.7 rad limit
/// (MODEL-hinf-i.md section 7).
pub const MAX_LEADER_YAW_ACC_RAD_S2: f64 = 0.5;

/// hinf-i's vertical specific thrust demand never goes below this fraction of g.
pub const MIN_COMPENSATED_THRUST: f64 = 0.3;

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
    /// The nominal vehicle, for its rotor mixer: the thrust four rotors really give when a
    /// command asks for less than none on one of them, which hinf-i's observer must know.
    pub mixer: VehicleParams,
}

impl From<&VehicleParams> for NominalModel {
    fn from(p: &VehicleParams) -> Self {
        Self {
            mass_kg: p.mass_kg,
            gravity_mps2: p.gravity_mps2,
            rotor_inertia_kg_m2: p.rotor_inertia_kg_m2,
            mixer: *p,
        }
    }
}

/// The translational law.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Law {
    Hinf(HinfGains),
    /// IBS with conditional integration against thrust and tilt saturation.
    Ibs(IbsGains),
    /// IBS as the paper has it: the integral winds up while the cascade saturates.
    IbsUnprotected(IbsGains),
    HinfI(HinfIGains),
}

impl Law {
    /// The leader sample this law's follower builds its target from. hinf-i bounds the
    /// leader's yaw acceleration to [`MAX_LEADER_YAW_ACC_RAD_S2`]: the sample carries the
    /// plant's true `psi_L''`, which a rotor clipped at zero speed spikes to metres per second
    /// squared of target acceleration through the lever arm (MODEL-hinf-i.md section 7). The
    /// paper's laws use the sample as it is, so their flights stay the paper's.
    #[inline]
    pub fn leader_sample(&self, raw: &LeaderSample) -> LeaderSample {
        match self {
            Law::HinfI(_) => hinf_i_leader_sample(raw),
            Law::Hinf(_) | Law::Ibs(_) | Law::IbsUnprotected(_) => *raw,
        }
    }
}

/// [`Law::leader_sample`] of hinf-i, for the batched core (which knows the law by its kind).
#[inline]
pub fn hinf_i_leader_sample(raw: &LeaderSample) -> LeaderSample {
    let max = MAX_LEADER_YAW_ACC_RAD_S2;
    LeaderSample { psi_acc_rad_s2: raw.psi_acc_rad_s2.clamp(-max, max), ..*raw }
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

/// A controller at a fixed control period. Its state is the IBS integral and the hinf-i
/// disturbance observer.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    pub law: Law,
    pub attitude: AttitudeGains,
    pub model: NominalModel,
    /// Control period, also the step of the IBS forward-Euler integral and of the observer.
    pub dt_s: f64,
    integral: Vector3<f64>,
    observer: DisturbanceObserver,
    /// hinf-i: the previous update's `zeta_d`, for the attitude-rate feedforward.
    zeta_d_prev: Option<Vector3<f64>>,
}

impl Controller {
    pub fn new(law: Law, attitude: AttitudeGains, model: NominalModel, dt_s: f64) -> Self {
        Self {
            law,
            attitude,
            model,
            dt_s,
            integral: Vector3::zeros(),
            observer: DisturbanceObserver::default(),
            zeta_d_prev: None,
        }
    }

    /// The IBS integral `xi` (zero for the other laws).
    pub fn integral(&self) -> Vector3<f64> {
        self.integral
    }

    /// The hinf-i disturbance estimate `delta^` in m/s^2 (zero for the other laws).
    pub fn disturbance_estimate(&self) -> Vector3<f64> {
        self.observer.estimate()
    }

    /// hinf-i's thrust-to-mass estimate `beta^ = m^ / m^est` (1 for the other laws).
    pub fn thrust_to_mass_estimate(&self) -> f64 {
        self.observer.thrust_to_mass()
    }

    /// Forgets the integral, for instance when the target jumps to a new leader. The observer
    /// keeps its estimate: the vehicle's disturbance does not change with its target.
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
        let pd = |k: &HinfGains| target.a + k.k_p.component_mul(&p_err) + k.k_v.component_mul(&v_err);
        // hinf-i: whether the thrust floor raised the vertical demand at this update.
        let mut floored = false;
        let mut a = match &self.law {
            Law::Hinf(k) => pd(k),
            Law::Ibs(k) | Law::IbsUnprotected(k) => {
                let xi = self.integral;
                let e2 = v_err + k.b.component_mul(&p_err) + k.k.component_mul(&xi);
                let one = Vector3::repeat(1.0);
                target.a
                    + (one - k.b.component_mul(&k.b) + k.k).component_mul(&p_err)
                    + (k.b + k.c).component_mul(&e2)
                    - k.b.component_mul(&k.k).component_mul(&xi)
            }
            Law::HinfI(k) => {
                let mut a = pd(&k.hinf) - self.observer.update(&x.v, &k.observer_rad_s, g, self.dt_s);
                // Without thrust the rotors lose their authority over the attitude: cancelling a
                // strong upward push, or a follower far above its slot asking to fall, would
                // leave the attitude loop clipping rotors at zero speed, which (their torque
                // demand making thrust) can hold a light vehicle in a tilt limit cycle. The
                // vertical demand stays at 0.3 g or more (MODEL-hinf-i.md section 4).
                let floor = MIN_COMPENSATED_THRUST * g - g;
                floored = a[2] < floor;
                a[2] = a[2].max(floor);
                a
            }
        };
        a[2] += g;

        let (sp, cp) = (trig.sin[2], trig.cos[2]);
        let cos_tilt = trig.cos[0] * trig.cos[1];
        // hinf-i commands thrust for the mass it estimates (`m^ / beta^`), so a light vehicle
        // is not asked for `m^ / m` times the thrust and, once the additive estimate lowers the
        // vertical demand, that much too much tilt.
        let mass_kg = match &self.law {
            Law::HinfI(_) => self.model.mass_kg / self.observer.thrust_to_mass(),
            _ => self.model.mass_kg,
        };
        let tt = thrust_and_tilt(&a, mass_kg, g, cos_tilt, sp, cp);
        let zeta_d = Vector3::new(tt.phi_d_rad, tt.theta_d_rad, target.psi_rad);
        let zeta_err = attitude_error(&zeta_d, &x.zeta);
        let mut torque_nm =
            attitude_torque(&self.attitude, &zeta_err, &x.eta, omega_r_rad_s, self.model.rotor_inertia_kg_m2);
        if let Law::HinfI(_) = &self.law {
            if let Some(prev) = self.zeta_d_prev {
                torque_nm +=
                    self.attitude.k_eta.component_mul(&attitude_rate_feedforward(&zeta_d, &prev, self.dt_s));
            }
            // A non-finite demand (the fault path flies hover thrust) is not differentiated.
            self.zeta_d_prev = zeta_d.iter().all(|x| x.is_finite()).then_some(zeta_d);
        }
        // While the floor holds hinf-i's thrust up, it asks its rotors for no torque they cannot
        // make at that thrust: a rotor clipped at zero speed would make thrust nobody asked for
        // and lift a light vehicle away (MODEL-hinf-i.md section 4). Above the floor a brief
        // clip costs less than the lost attitude authority (the leader-only pulses recover
        // 0.5 s later with the limit always on), so the command stays as the law asks.
        let torque_nm = match &self.law {
            Law::HinfI(_) if floored => {
                let p = &self.model.mixer;
                torque_within_rotors(tt.thrust_n, &torque_nm, p.kf_n_s2, p.kd_nm_s2, p.arm_m * p.kf_n_s2)
            }
            _ => torque_nm,
        };
        match &self.law {
            Law::Hinf(_) => {}
            // Forward Euler: xi_{k+1} = xi_k + dt e1_k, used from the next update on. The
            // integral raises `a` (its coefficient is c k > 0), so an axis whose demand a limit
            // cuts stops integrating an error that would raise it further.
            Law::Ibs(_) => {
                let allowed = tt.saturation.integrable(&a, &p_err);
                for (i, ok) in allowed.into_iter().enumerate() {
                    if ok {
                        self.integral[i] += p_err[i] * self.dt_s;
                    }
                }
            }
            Law::IbsUnprotected(_) => self.integral += p_err * self.dt_s,
            Law::HinfI(_) => {
                // The thrust direction R e of the measured attitude, with the thrust the rotors
                // give: at a low thrust the mixer's clipping adds to it, and an observer that
                // believed the command would wind up against the floor.
                let rotors = plant::mix(&Command { thrust_n: tt.thrust_n, torque_nm }, &self.model.mixer);
                let (s, c) = (&trig.sin, &trig.cos);
                let dir =
                    Vector3::new(cp * s[1] * c[0] + sp * s[0], sp * s[1] * c[0] - cp * s[0], c[1] * c[0]);
                self.observer.applied(&x.v, &(dir * (rotors.thrust_n / self.model.mass_kg)));
            }
        }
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

    fn controllers() -> [Controller; 4] {
        let p = VehicleParams::TABLE_I;
        let g = HinfDesign::default().design(&p.inertia_kg_m2).expect("valid");
        let i = crate::HinfIDesign::default().design(&p.inertia_kg_m2).expect("valid");
        [
            Controller::new(Law::Hinf(g), g.attitude(), (&p).into(), 1e-3),
            Controller::new(Law::Ibs(IbsGains::default()), g.attitude(), (&p).into(), 1e-3),
            Controller::new(Law::IbsUnprotected(IbsGains::default()), g.attitude(), (&p).into(), 1e-3),
            Controller::new(Law::HinfI(i), i.attitude(), (&p).into(), 1e-3),
        ]
    }

    /// Flies `c` on a vehicle with `mass_factor` times the nominal mass towards `target` for
    /// `seconds`, the rotors as SPEC has them; returns the final state.
    fn fly(
        c: &mut Controller,
        mass_factor: f64,
        start: Vector3<f64>,
        target: &Target,
        seconds: f64,
    ) -> State {
        let truth = VehicleParams::TABLE_I.with_mass_factor(mass_factor);
        let mut v = plant::Vehicle::new(truth, State::at_rest(start, 0.0));
        for k in 0..(seconds / c.dt_s).round() as u64 {
            let out = c.update(&v.state, target, v.last.omega_r_rad_s);
            v.step(k, &out.command, &plant::Disturbance::default(), c.dt_s);
        }
        v.state
    }

    #[test]
    fn hinf_i_removes_the_offset_of_a_wrong_mass_and_h_infinity_does_not() {
        let target = Target::hold(Vector3::new(0.0, 0.0, 1.0), 0.0);
        for factor in [1.3, 0.7, 1.2] {
            let [mut h, _, _, mut i] = controllers();
            let end = fly(&mut h, factor, target.p, &target, 20.0);
            // A PD law settles (m/m^ - 1) g / K_p below the target.
            let expected = (factor - 1.0) * 9.81 / 4.0;
            assert!((target.p[2] - end.p[2] - expected).abs() < 1e-3, "{factor}: {}", end.p[2]);
            let end = fly(&mut i, factor, target.p, &target, 20.0);
            // The thrust-to-mass estimate learns with a 1 s time constant: 20 s leave 1e-6 m.
            assert!((end.p - target.p).norm() < 1e-5, "hinf-i, mass x{factor}: {:?}", end.p);
            // Hovering takes factor m^ g: the thrust-to-mass estimate learns m^ / m = 1 / factor
            // and leaves the additive estimate only what it has not learnt yet (2e-5 g).
            assert!(
                (i.thrust_to_mass_estimate() - 1.0 / factor).abs() < 1e-4,
                "{}",
                i.thrust_to_mass_estimate()
            );
            assert!(i.disturbance_estimate().norm() < 1e-3, "{:?}", i.disturbance_estimate());
        }
    }

    #[test]
    fn saturation_winds_up_only_the_unprotected_integral() {
        // 30 m away: the tilt saturates for seconds on the way.
        let target = Target::hold(Vector3::new(30.0, 0.0, 1.0), 0.0);
        let [_, mut protected, mut unprotected, mut hinf_i] = controllers();
        fly(&mut protected, 1.0, Vector3::new(0.0, 0.0, 1.0), &target, 3.0);
        fly(&mut unprotected, 1.0, Vector3::new(0.0, 0.0, 1.0), &target, 3.0);
        fly(&mut hinf_i, 1.0, Vector3::new(0.0, 0.0, 1.0), &target, 3.0);
        let (p, u) = (protected.integral()[0], unprotected.integral()[0]);
        assert!(u > 40.0, "the unprotected integral grows with the error: {u}");
        assert!(p < 0.2 * u, "protected {p}, unprotected {u}");
        // The observer sees the applied tilt, not the demand: no disturbance, no estimate.
        assert!(hinf_i.disturbance_estimate().norm() < 0.05, "{:?}", hinf_i.disturbance_estimate());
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
        let [_, mut c, _, _] = controllers();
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
        let [mut c, ..] = controllers();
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
    #[test]
    fn only_hinf_i_bounds_the_leaders_yaw_acceleration() {
        let raw = LeaderSample {
            p: Vector3::new(1.0, 2.0, 3.0),
            v: Vector3::new(0.1, 0.2, 0.3),
            a: Vector3::new(-4.0, 5.0, 6.0),
            psi_rad: 0.4,
            psi_rate_rad_s: 1.5,
            psi_acc_rad_s2: -30.0,
        };
        let [h, ibs, unprotected, i] = controllers();
        for c in [h, ibs, unprotected] {
            assert_eq!(c.law.leader_sample(&raw), raw, "the paper's laws take the sample as it is");
        }
        let bounded = i.law.leader_sample(&raw);
        assert_eq!(bounded, LeaderSample { psi_acc_rad_s2: -MAX_LEADER_YAW_ACC_RAD_S2, ..raw });
        let small = LeaderSample { psi_acc_rad_s2: 0.3, ..raw };
        assert_eq!(i.law.leader_sample(&small), small, "within the bound: untouched");
    }
}
