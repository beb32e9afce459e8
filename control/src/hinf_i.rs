//! hinf-i: the H-infinity law of Theorem 2 with integral action through a disturbance
//! observer (derivation: `docs/MODEL-hinf-i.md`). Per axis,
//!
//! ```text
//! a      = a_d + g e + K_p p~ + K_v v~ - delta^
//! delta^ = the specific-force disturbance seen over the last step, low-passed at L rad/s:
//!          delta_k = (v_k - v_{k-1}) / dt - (f_{k-1} / m^) R(zeta_{k-1}) e + g e
//!          delta^ += (1 - exp(-L dt)) (delta_k - delta^)
//! ```
//!
//! The estimate integrates the mismatch between the velocity the vehicle reached and the one
//! its own applied thrust explains, so it removes a constant offset (model error, payload) as
//! an integral of the tracking error would, but it sees nothing of a reference transient: the
//! initial approach and a pulse-free path fly exactly as H-infinity. It uses the thrust and
//! attitude actually applied, so saturation cannot wind it up.
//!
//! Design (the extension of Theorem 2): the tracking gains are Theorem 2's for
//! `gamma_T = sqrt(gamma^2 - 1)` (conditions (15)-(18) at `gamma_T`), and the storage
//! `V = V_T2 + gamma_T^2 L |eps|^2 / 2` (`eps` the observer's velocity error) bounds the L2 gain
//! from the disturbance to `z` (with the total command `u_t`) by `sqrt(gamma_T^2 + 1) = gamma`.
//! Named conditions beyond Theorem 2's: (D1) `gamma > sqrt 2`, (D2) `L > 0`.
//!
//! The thrust-to-mass estimate (MODEL-hinf-i.md section 3a): `beta^ ~ m^ / m` moves along the
//! thrust by what the observer sees, `beta^' = (k_beta / g^2) phi . delta^` with `phi` the
//! nominal specific thrust, projected to [`MASS_FACTOR_RANGE`] ((D3), (D4)); the cascade
//! commands thrust for `m^ / beta^`, so a light vehicle is not over-tilted by `m^ / m`.

use crate::gains::{check_positive, GainError, HinfDesign, HinfGains};
use crate::AttitudeGains;
use nalgebra::Vector3;
use plant::E3;
use serde::{Deserialize, Serialize};

/// The estimate is held within this many m/s^2 per axis (projection to known bounds): a
/// disturbance beyond 2 g cannot be flown against with thrust <= 4 m^ g and tilt <= 0.7 rad,
/// and the bound caps what a velocity glitch can do.
pub const MAX_ESTIMATE_MPS2: f64 = 2.0 * 9.81;

/// The true mass hinf-i is built for, as factors on the nominal mass (condition (D3)): the
/// projection set of the thrust-to-mass estimate. Half to twice the nominal mass covers the
/// study's +-30 % and +20 %, the campaign's +-30 % and the 0.6-1.4 closed-loop tests with
/// margin; a vehicle outside it keeps the estimate at the bound and the additive observer
/// takes the rest, as before the estimate existed.
pub const MASS_FACTOR_RANGE: [f64; 2] = [0.5, 2.0];

/// Bandwidth of the thrust-to-mass estimate at hover, `k_beta` in rad/s (condition (D4)): a
/// 1 s time constant, twenty times slower than the observer (L = 20 rad/s), so a 0.25 s force
/// pulse of `F / m` along the thrust moves the estimate by about `0.25 F / (m g)` only; the
/// campaign's pulses come after 12 s, when a mass error is learnt to `exp(-12)`.
pub const THRUST_TO_MASS_RAD_S: f64 = 1.0;

// (D3) and (D4) as far as constants can state them: the range holds the nominal mass and the
// estimate moves. (That the true mass is inside the range is the vehicle's, not checkable here.)
const _: () = assert!(
    THRUST_TO_MASS_RAD_S > 0.0
        && MASS_FACTOR_RANGE[0] > 0.0
        && MASS_FACTOR_RANGE[0] <= 1.0
        && MASS_FACTOR_RANGE[1] >= 1.0
);

/// The design inputs of hinf-i: Theorem 2's gamma and weights, and the observer bandwidth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HinfIDesign {
    /// gamma bounds the whole loop; the tracking part is designed for `sqrt(gamma^2 - 1)`.
    pub hinf: HinfDesign,
    /// Disturbance-observer bandwidth `L` per axis (rad/s).
    pub observer_rad_s: Vector3<f64>,
}

impl Default for HinfIDesign {
    /// The H-infinity defaults (gamma = 2, SPEC weights) and L = 20 rad/s on every axis: a
    /// 50 ms time constant, fast against the 0.25 s pulses and against a vehicle accelerating
    /// with a wrong mass (the lag leaves `delta' / L`). The observer sees the measured attitude,
    /// so the attitude loop's lag does not enter it; a noisy velocity would argue for less.
    fn default() -> Self {
        Self { hinf: HinfDesign::default(), observer_rad_s: Vector3::repeat(20.0) }
    }
}

/// hinf-i gains: Theorem 2's four diagonal gains and the observer bandwidth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HinfIGains {
    pub hinf: HinfGains,
    pub observer_rad_s: Vector3<f64>,
}

impl HinfIGains {
    pub fn attitude(&self) -> AttitudeGains {
        self.hinf.attitude()
    }
}

fn check_observer(l: &Vector3<f64>) -> Result<(), GainError> {
    check_positive("L", l).map_err(|e| match e {
        GainError::NotFinite { axis, value, .. } | GainError::NotPositive { axis, value, .. } => {
            GainError::ObserverBandwidth { axis, value }
        }
        other => other,
    })
}

impl HinfIDesign {
    /// (D1): `gamma_T = sqrt(gamma^2 - 1)`, which must exceed 1.
    pub fn tracking_gamma(&self) -> Result<f64, GainError> {
        let g = self.hinf.gamma;
        if !(g.is_finite() && g * g > 2.0) {
            return Err(GainError::IntegralGamma(g));
        }
        Ok((g * g - 1.0).sqrt())
    }

    /// Theorem 2's design inputs for the tracking loop: the same weights at `gamma_T`.
    pub fn tracking_design(&self) -> Result<HinfDesign, GainError> {
        Ok(HinfDesign { gamma: self.tracking_gamma()?, ..self.hinf })
    }

    /// The minimal gains: Theorem 2 at `gamma_T`, and this design's observer bandwidth.
    pub fn design(&self, j: &Vector3<f64>) -> Result<HinfIGains, GainError> {
        let inner = self.tracking_design()?;
        check_observer(&self.observer_rad_s)?;
        Ok(HinfIGains { hinf: inner.design(j)?, observer_rad_s: self.observer_rad_s })
    }

    /// Checks given gains: (D1), (D2), then (15)-(18) and the positivity of `V` at `gamma_T`.
    pub fn check(&self, gains: &HinfIGains, j: &Vector3<f64>) -> Result<(), GainError> {
        let inner = self.tracking_design()?;
        check_observer(&gains.observer_rad_s)?;
        inner.check(&gains.hinf, j)
    }
}

/// The observer's state: the additive estimate, the thrust-to-mass estimate, and what the
/// last update measured and applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbanceObserver {
    /// `delta^` (m/s^2, world frame).
    estimate: Vector3<f64>,
    /// `beta^`, the estimated `m^ / m`: the true specific thrust is `beta (f / m^) R e`.
    thrust_to_mass: f64,
    /// Velocity at the last update and the nominal specific thrust `phi = (f / m^) R e`
    /// applied after it.
    last: Option<(Vector3<f64>, Vector3<f64>)>,
}

impl Default for DisturbanceObserver {
    /// No disturbance and the nominal mass: the first flight of hinf-i is H-infinity's.
    fn default() -> Self {
        Self { estimate: Vector3::zeros(), thrust_to_mass: 1.0, last: None }
    }
}

impl DisturbanceObserver {
    pub fn estimate(&self) -> Vector3<f64> {
        self.estimate
    }

    /// `beta^ = m^ / m^est`: the cascade commands thrust for the mass `m^ / beta^`.
    pub fn thrust_to_mass(&self) -> f64 {
        self.thrust_to_mass
    }

    /// Folds in the step since the last update (nothing on the first) and returns `delta^`;
    /// then moves `beta^` along the thrust by what `delta^` says (MODEL-hinf-i.md section 4).
    #[inline]
    pub fn update(
        &mut self,
        v: &Vector3<f64>,
        observer_rad_s: &Vector3<f64>,
        gravity_mps2: f64,
        dt_s: f64,
    ) -> Vector3<f64> {
        if let Some((v_prev, phi)) = self.last {
            let measured = (v - v_prev) / dt_s - phi * self.thrust_to_mass + E3 * gravity_mps2;
            // Exact discretisation of delta^' = L (delta - delta^): stable for every L dt > 0.
            let alpha = observer_rad_s.map(|l| -(-l * dt_s).exp_m1());
            self.estimate += alpha.component_mul(&(measured - self.estimate));
            self.estimate = self.estimate.map(|x| x.clamp(-MAX_ESTIMATE_MPS2, MAX_ESTIMATE_MPS2));
            self.thrust_to_mass =
                adapt_thrust_to_mass(self.thrust_to_mass, &phi, &self.estimate, gravity_mps2, dt_s);
        }
        self.estimate
    }

    /// Records the velocity of this update and the nominal specific thrust `(f / m^) R e`
    /// applied until the next.
    #[inline]
    pub fn applied(&mut self, v: &Vector3<f64>, nominal_specific_thrust: &Vector3<f64>) {
        self.last = Some((*v, *nominal_specific_thrust));
    }
}

/// One forward-Euler step of `beta^' = (k_beta / g^2) phi . delta^` (condition (D4)),
/// projected to the documented mass range (D3). The dot product is written out so the
/// batched core can repeat it operation for operation.
#[inline]
pub fn adapt_thrust_to_mass(
    beta: f64,
    phi: &Vector3<f64>,
    estimate: &Vector3<f64>,
    gravity_mps2: f64,
    dt_s: f64,
) -> f64 {
    let along = phi[0] * estimate[0] + phi[1] * estimate[1] + phi[2] * estimate[2];
    let rate = THRUST_TO_MASS_RAD_S / (gravity_mps2 * gravity_mps2);
    let [light, heavy] = MASS_FACTOR_RANGE;
    (beta + dt_s * rate * along).clamp(1.0 / heavy, 1.0 / light)
}

/// Bound of hinf-i's attitude-rate feedforward per axis (rad/s). The attitude law tracks
/// `zeta_d` with `eta_d = 0`, so a tilt demand that ramps is followed `K_eta / K_zeta` (0.1 s)
/// late: on the figure-eight that lag alone left 15 mm of tracking error, for every controller.
/// Feeding `eta_d` forward removes it (0.4 mm), but a force pulse makes `zeta_d` jump, and its
/// unbounded derivative kicked the follower away (path2 leader-only: 1.9 m). The bound lets
/// through the flight tests' tilt rates (below 0.1 rad/s) and what a pulse's recovery needs
/// (MODEL-hinf-i.md section 6 measures 0.1, 0.3, 1 and 3 rad/s).
pub const MAX_ATTITUDE_RATE_FF_RAD_S: f64 = 0.3;

/// hinf-i's attitude-rate feedforward: `eta_d`, the change of `zeta_d` since the previous
/// control update (`zeta_d_prev`, the yaw wrapped) over `dt_s`, each axis within
/// [`MAX_ATTITUDE_RATE_FF_RAD_S`]; its torque is `K_eta eta_d`, added to the attitude law's.
#[inline]
pub fn attitude_rate_feedforward(
    zeta_d: &Vector3<f64>,
    zeta_d_prev: &Vector3<f64>,
    dt_s: f64,
) -> Vector3<f64> {
    let max = MAX_ATTITUDE_RATE_FF_RAD_S;
    (crate::cascade::attitude_error(zeta_d, zeta_d_prev) / dt_s).map(|r| r.clamp(-max, max))
}

/// hinf-i's torque command scaled (direction kept) so that the nominal mixer (`plant::mix`)
/// gives no rotor less than zero speed at `thrust_n`. A clipped rotor turns an unrealisable
/// torque demand into thrust nobody asked for: on a light vehicle with its tilt saturated that
/// thrust lifted it away from its slot (MODEL-hinf-i.md section 7). `kf`, `kd` and `lkf =
/// arm kf` are the nominal rotor's; a non-finite torque passes unchanged (the fault path).
#[inline]
pub fn torque_within_rotors(
    thrust_n: f64,
    torque_nm: &Vector3<f64>,
    kf: f64,
    kd: f64,
    lkf: f64,
) -> Vector3<f64> {
    let quarter = 0.25 * (thrust_n / kf);
    let (a, b, c) = (torque_nm[0] / lkf, torque_nm[1] / lkf, torque_nm[2] / kd);
    // Rotor i's squared speed is `quarter + share[i]` (plant::mix): the torque's share of it.
    let share = [-0.25 * c - 0.5 * b, 0.25 * c - 0.5 * a, -0.25 * c + 0.5 * b, 0.25 * c + 0.5 * a];
    let scale = share.iter().filter(|q| **q < 0.0).fold(1.0f64, |k, q| k.min(quarter / -q));
    torque_nm * scale
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const J: Vector3<f64> = Vector3::new(4.4e-3, 4.4e-3, 8.8e-3);

    #[test]
    fn the_attitude_rate_feedforward_is_the_change_of_zeta_d_bounded_per_axis() {
        let dt = 1e-3;
        let prev = Vector3::new(0.1, -0.2, std::f64::consts::PI - 1e-4);
        // 0.05 rad/s roll, 5 rad/s pitch (a pulse's jump: clipped), yaw across +-pi: 0.2 rad/s.
        let now = Vector3::new(0.1 + 0.05 * dt, -0.2 + 5.0 * dt, -std::f64::consts::PI + 1e-4);
        let eta_d = attitude_rate_feedforward(&now, &prev, dt);
        assert!((eta_d[0] - 0.05).abs() < 1e-9, "{eta_d}");
        assert_eq!(eta_d[1], MAX_ATTITUDE_RATE_FF_RAD_S);
        assert!((eta_d[2] - 0.2).abs() < 1e-6, "the short way round: {eta_d}");
    }

    #[test]
    fn default_design_is_theorem_2_at_gamma_t() {
        let g = HinfIDesign::default().design(&J).expect("valid");
        // gamma_T = sqrt 3, a = 3/2: K_p = sqrt(18), K_v = sqrt(1.5 (4 + 2 sqrt 18)).
        approx::assert_relative_eq!(g.hinf.k_p, Vector3::repeat(18f64.sqrt()), epsilon = 1e-12);
        approx::assert_relative_eq!(
            g.hinf.k_v,
            Vector3::repeat((1.5 * (4.0 + 2.0 * 18f64.sqrt())).sqrt()),
            epsilon = 1e-12
        );
        assert_eq!(g.observer_rad_s, Vector3::repeat(20.0));
    }

    #[test]
    fn each_new_condition_is_named() {
        let low =
            HinfIDesign { hinf: HinfDesign { gamma: 1.4, ..HinfDesign::default() }, ..Default::default() };
        let e = low.design(&J).expect_err("gamma_T < 1").to_string();
        assert!(e.starts_with("(D1)"), "{e}");
        let d = HinfIDesign::default();
        let mut g = d.design(&J).expect("valid");
        g.observer_rad_s[1] = 0.0;
        let e = d.check(&g, &J).expect_err("L = 0").to_string();
        assert_eq!(e, "(D2) the observer bandwidth L on y must be a finite number > 0 rad/s, got 0");
        // H-infinity's own gains are too weak for gamma_T = sqrt 3: (15) names it.
        let weak = HinfIGains {
            hinf: HinfDesign::default().design(&J).expect("valid"),
            observer_rad_s: d.observer_rad_s,
        };
        let e = d.check(&weak, &J).expect_err("designed for gamma 2, not sqrt 3").to_string();
        assert!(e.contains("K_p on x: 4 < 4.24 required by (15)"), "{e}");
    }

    fn weights() -> impl Strategy<Value = Vector3<f64>> {
        (1e-3f64..50.0, 1e-3f64..50.0, 1e-3f64..50.0).prop_map(|(a, b, c)| Vector3::new(a, b, c))
    }

    proptest! {
        #[test]
        fn designed_gains_satisfy_every_condition(
            gamma in 1.4143f64..=20.0, w1 in weights(), w2 in weights(), w3 in weights(), w4 in weights(),
            l in weights(),
        ) {
            let d = HinfIDesign { hinf: HinfDesign { gamma, w1, w2, w3, w4 }, observer_rad_s: l };
            let g = d.design(&J).expect("valid design");
            let hinf = HinfGains {
                k_p: g.hinf.k_p * (1.0 + 1e-12),
                k_v: g.hinf.k_v * (1.0 + 4e-12),
                k_zeta: g.hinf.k_zeta * (1.0 + 1e-12),
                k_eta: g.hinf.k_eta * (1.0 + 4e-12),
            };
            let nudged = HinfIGains { hinf, ..g };
            prop_assert!(d.check(&nudged, &J).is_ok(), "{:?}", d.check(&nudged, &J));
        }

        #[test]
        fn each_violated_condition_is_reported(gamma in 1.4143f64..=20.0, w1 in weights(), w3 in weights(), axis in 0usize..3) {
            let d = HinfIDesign { hinf: HinfDesign { gamma, w1, w3, ..HinfDesign::default() }, ..Default::default() };
            let g = d.design(&J).expect("valid design");
            let mut bad = g;
            bad.hinf.k_v[axis] *= 0.9;
            let Err(GainError::Violated(v)) = d.check(&bad, &J) else { panic!("(17) not reported") };
            prop_assert!(v.iter().any(|x| x.condition == crate::gains::Condition::Eq17 && x.axis == axis));
            let mut bad = g;
            bad.observer_rad_s[axis] = -1.0;
            let named = matches!(d.check(&bad, &J), Err(GainError::ObserverBandwidth { axis: a, .. }) if a == axis);
            prop_assert!(named, "(D2) not reported on axis {}", axis);
        }
    }

    #[test]
    fn a_constant_disturbance_is_explained_exactly() {
        // A vehicle that hovers on thrust that should accelerate it 0.5 m/s^2 upwards, pushed
        // 0.3 m/s^2 sideways: constant disturbances, integrated at 1 kHz. Along the thrust the
        // disturbance cannot be told from a mass error and goes to the thrust-to-mass estimate;
        // across it, it stays additive.
        let (dt, l, g) = (1e-3, Vector3::repeat(10.0), 9.81);
        let applied = Vector3::new(0.0, 0.0, g + 0.5);
        let mut obs = DisturbanceObserver::default();
        let mut v = Vector3::zeros();
        for _ in 0..15_000 {
            obs.update(&v, &l, g, dt);
            obs.applied(&v, &applied);
            v[1] += 0.3 * dt;
        }
        let explained = applied * obs.thrust_to_mass() + obs.estimate() - E3 * g;
        approx::assert_relative_eq!(explained, Vector3::new(0.0, 0.3, 0.0), epsilon = 1e-9);
        approx::assert_relative_eq!(obs.thrust_to_mass(), g / (g + 0.5), epsilon = 1e-9);
    }

    /// Flies the observer alone on a vehicle of `mass_factor` x nominal that applies the
    /// nominal specific thrust `phi` for `seconds` at 1 kHz; returns it.
    fn learn(mass_factor: f64, phi: Vector3<f64>, seconds: f64) -> DisturbanceObserver {
        let (dt, l, g) = (1e-3, Vector3::repeat(20.0), 9.81);
        let (mut obs, mut v) = (DisturbanceObserver::default(), Vector3::zeros());
        for _ in 0..(seconds / dt) as usize {
            obs.update(&v, &l, g, dt);
            obs.applied(&v, &phi);
            v += (phi / mass_factor - E3 * g) * dt;
        }
        obs
    }

    #[test]
    fn a_wrong_mass_is_learnt_as_the_thrust_to_mass_ratio() {
        // Thrust for 1.1 g, slightly tilted: the vehicle accelerates, the observer only sees
        // the specific force its model does not explain.
        let phi = Vector3::new(0.8, -0.5, 1.1 * 9.81);
        for factor in [0.6, 0.8, 1.0, 1.3, 1.9] {
            let obs = learn(factor, phi, 15.0);
            approx::assert_relative_eq!(obs.thrust_to_mass(), 1.0 / factor, epsilon = 1e-6);
            assert!(obs.estimate().norm() < 1e-6, "x{factor}: {:?}", obs.estimate());
        }
    }

    #[test]
    fn a_mass_outside_the_range_stops_at_its_bound_and_the_rest_stays_additive() {
        let phi = Vector3::new(0.0, 0.0, 9.81);
        let [light, heavy] = MASS_FACTOR_RANGE;
        for (factor, bound) in [(0.3, 1.0 / light), (3.0, 1.0 / heavy)] {
            let obs = learn(factor, phi, 15.0);
            assert_eq!(obs.thrust_to_mass(), bound, "x{factor}");
            // The additive estimate carries what the bound leaves: (1/factor - bound) g.
            let rest = (1.0 / factor - bound) * 9.81;
            approx::assert_relative_eq!(obs.estimate(), E3 * rest, epsilon = 1e-6);
        }
    }

    #[test]
    fn the_estimate_learns_at_its_bandwidth_at_hover() {
        // Linearised: beta~' = -k_beta beta~ at |phi| = g. After 1/k_beta, 1/e of the error is left.
        let obs = learn(0.8, Vector3::new(0.0, 0.0, 9.81), 1.0 / THRUST_TO_MASS_RAD_S);
        let left = (1.25 - obs.thrust_to_mass()) / 0.25;
        assert!((left - (-1.0f64).exp()).abs() < 0.03, "{left}");
    }
    #[test]
    fn the_torque_is_scaled_to_what_the_rotors_can_make_at_the_thrust() {
        let p = plant::VehicleParams::TABLE_I;
        let (kf, kd, lkf) = (p.kf_n_s2, p.kd_nm_s2, p.arm_m * p.kf_n_s2);
        let small = Vector3::new(0.01, -0.02, 0.001);
        assert_eq!(torque_within_rotors(4.905, &small, kf, kd, lkf), small, "within authority: as asked");
        let large = Vector3::new(0.5, -0.3, 0.05);
        let limited = torque_within_rotors(1.0, &large, kf, kd, lkf);
        approx::assert_relative_eq!(limited.normalize(), large.normalize(), epsilon = 1e-12);
        assert!(limited.norm() < large.norm());
        // The mixer now gives what was asked: thrust and torque, one rotor at zero speed.
        let got = plant::mix(&plant::Command { thrust_n: 1.0, torque_nm: limited }, &p);
        approx::assert_relative_eq!(got.thrust_n, 1.0, epsilon = 1e-9);
        approx::assert_relative_eq!(got.torque_nm, limited, epsilon = 1e-9);
        assert!(got.rotor_rad_s.iter().any(|w| *w < 1e-3), "{:?}", got.rotor_rad_s);
        let nan = Vector3::new(f64::NAN, 0.0, 0.0);
        assert!(torque_within_rotors(1.0, &nan, kf, kd, lkf)[0].is_nan(), "the fault path sees it");
    }
}
