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

use crate::gains::{check_positive, GainError, HinfDesign, HinfGains};
use crate::AttitudeGains;
use nalgebra::Vector3;
use plant::E3;
use serde::{Deserialize, Serialize};

/// The estimate is held within this many m/s^2 per axis (projection to known bounds): a
/// disturbance beyond 2 g cannot be flown against with thrust <= 4 m^ g and tilt <= 0.7 rad,
/// and the bound caps what a velocity glitch can do.
pub const MAX_ESTIMATE_MPS2: f64 = 2.0 * 9.81;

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

/// The observer's state: the estimate and what the last update measured and applied.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DisturbanceObserver {
    /// `delta^` (m/s^2, world frame).
    estimate: Vector3<f64>,
    /// Velocity at the last update and the specific thrust `(f / m^) R e` applied after it.
    last: Option<(Vector3<f64>, Vector3<f64>)>,
}

impl DisturbanceObserver {
    pub fn estimate(&self) -> Vector3<f64> {
        self.estimate
    }

    /// Folds in the step since the last update (nothing on the first) and returns `delta^`.
    #[inline]
    pub fn update(
        &mut self,
        v: &Vector3<f64>,
        observer_rad_s: &Vector3<f64>,
        gravity_mps2: f64,
        dt_s: f64,
    ) -> Vector3<f64> {
        if let Some((v_prev, applied)) = self.last {
            let measured = (v - v_prev) / dt_s - applied + E3 * gravity_mps2;
            // Exact discretisation of delta^' = L (delta - delta^): stable for every L dt > 0.
            let alpha = observer_rad_s.map(|l| -(-l * dt_s).exp_m1());
            self.estimate += alpha.component_mul(&(measured - self.estimate));
            self.estimate = self.estimate.map(|x| x.clamp(-MAX_ESTIMATE_MPS2, MAX_ESTIMATE_MPS2));
        }
        self.estimate
    }

    /// Records the velocity of this update and the specific thrust applied until the next.
    #[inline]
    pub fn applied(&mut self, v: &Vector3<f64>, specific_thrust: &Vector3<f64>) {
        self.last = Some((*v, *specific_thrust));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const J: Vector3<f64> = Vector3::new(4.4e-3, 4.4e-3, 8.8e-3);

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
    fn a_constant_disturbance_is_estimated_exactly() {
        // A vehicle that hovers on thrust that should accelerate it 0.5 m/s^2 upwards: a
        // constant -0.5 m/s^2 disturbance, integrated at 1 kHz.
        let (dt, l, g) = (1e-3, Vector3::repeat(10.0), 9.81);
        let applied = Vector3::new(0.0, 0.0, g + 0.5);
        let mut obs = DisturbanceObserver::default();
        for _ in 0..3000 {
            obs.update(&Vector3::zeros(), &l, g, dt);
            obs.applied(&Vector3::zeros(), &applied);
        }
        approx::assert_relative_eq!(obs.estimate(), Vector3::new(0.0, 0.0, -0.5), epsilon = 1e-9);
    }
}
