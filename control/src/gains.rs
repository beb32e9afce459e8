//! Gains. H-infinity gains come from Theorem 2 (MODEL.md section 5), per axis:
//!
//! ```text
//! a = g^2 / (g^2 - 1)
//! K_p = sqrt(a W1)   K_zeta = sqrt(a W2)   K_v = sqrt(a (W3 + 2 K_p))   K_eta = sqrt(a (W4 + 2 J K_zeta))
//! C_p = K_p K_v (1 - 1/g^2)   C_zeta = K_zeta K_eta (1 - 1/g^2)
//! ```
//!
//! Given gains are checked against (15)-(18) and the positivity of `V`
//! (`C_p K_v >= K_p^2`, `C_zeta K_eta >= J K_zeta^2`).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::fmt;

const AXES: [&str; 3] = ["x", "y", "z"];

/// The H-infinity design inputs: attenuation level and the weights of `z = h(x)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HinfDesign {
    pub gamma: f64,
    pub w1: Vector3<f64>,
    pub w2: Vector3<f64>,
    pub w3: Vector3<f64>,
    pub w4: Vector3<f64>,
}

impl Default for HinfDesign {
    /// MODEL.md section 5: gamma = 2, W1 = 12, W2 = 3, W3 = 4, W4 = 0.01 on every axis.
    fn default() -> Self {
        Self {
            gamma: 2.0,
            w1: Vector3::repeat(12.0),
            w2: Vector3::repeat(3.0),
            w3: Vector3::repeat(4.0),
            w4: Vector3::repeat(0.01),
        }
    }
}

/// Diagonal H-infinity gains, one entry per axis. `k_zeta`, `k_eta` also serve as the attitude
/// gains of the IBS controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HinfGains {
    pub k_p: Vector3<f64>,
    pub k_v: Vector3<f64>,
    pub k_zeta: Vector3<f64>,
    pub k_eta: Vector3<f64>,
}

impl HinfGains {
    pub fn attitude(&self) -> AttitudeGains {
        AttitudeGains { k_zeta: self.k_zeta, k_eta: self.k_eta }
    }
}

/// Attitude law gains `tau = K_zeta zeta~ + K_eta eta~ + G(eta)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AttitudeGains {
    pub k_zeta: Vector3<f64>,
    pub k_eta: Vector3<f64>,
}

/// Integral-backstepping translational gains (MODEL.md section 6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IbsGains {
    pub b: Vector3<f64>,
    pub c: Vector3<f64>,
    pub k: Vector3<f64>,
}

impl Default for IbsGains {
    fn default() -> Self {
        Self { b: Vector3::repeat(2.0), c: Vector3::repeat(2.0), k: Vector3::repeat(1.0) }
    }
}

impl IbsGains {
    /// Every gain must be finite and positive for `V' = -b e1^2 - c e2^2` to be negative.
    pub fn validate(&self) -> Result<(), GainError> {
        for (name, v) in [("b", &self.b), ("c", &self.c), ("k", &self.k)] {
            check_positive(name, v)?;
        }
        Ok(())
    }
}

/// One condition of Theorem 2 (or the positivity of `V`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Condition {
    Eq15,
    Eq16,
    Eq17,
    Eq18,
    /// `C_p K_v >= K_p^2`.
    PositiveTranslation,
    /// `C_zeta K_eta >= J K_zeta^2`.
    PositiveRotation,
}

impl fmt::Display for Condition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Condition::Eq15 => "(15)",
            Condition::Eq16 => "(16)",
            Condition::Eq17 => "(17)",
            Condition::Eq18 => "(18)",
            Condition::PositiveTranslation => "V >= 0 (C_p K_v >= K_p^2)",
            Condition::PositiveRotation => "V >= 0 (C_zeta K_eta >= J K_zeta^2)",
        })
    }
}

/// A violated condition: `quantity on axis: value < required required by condition`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Violation {
    pub condition: Condition,
    pub axis: usize,
    pub quantity: &'static str,
    pub value: f64,
    pub required: f64,
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} on {}: {} < {} required by {}",
            self.quantity,
            AXES[self.axis],
            sig3(self.value),
            sig3(self.required),
            self.condition
        )
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GainError {
    #[error("gamma must be a finite number > 1 (Theorem 2 has no solution otherwise), got {0}")]
    Gamma(f64),
    #[error("{name} on {axis} must be finite, got {value}", axis = AXES[*.axis])]
    NotFinite { name: &'static str, axis: usize, value: f64 },
    #[error("{name} on {axis} must be > 0, got {value}", axis = AXES[*.axis])]
    NotPositive { name: &'static str, axis: usize, value: f64 },
    #[error("{}", .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    Violated(Vec<Violation>),
    #[error("(D1) hinf-i needs gamma > sqrt 2 (its tracking loop is designed for gamma_T = sqrt(gamma^2 - 1) > 1), got {0}")]
    IntegralGamma(f64),
    #[error("(D2) the observer bandwidth L on {axis} must be a finite number > 0 rad/s, got {value}", axis = AXES[*.axis])]
    ObserverBandwidth { axis: usize, value: f64 },
}

pub(crate) fn check_positive(name: &'static str, v: &Vector3<f64>) -> Result<(), GainError> {
    for axis in 0..3 {
        let value = v[axis];
        if !value.is_finite() {
            return Err(GainError::NotFinite { name, axis, value });
        }
        if value <= 0.0 {
            return Err(GainError::NotPositive { name, axis, value });
        }
    }
    Ok(())
}

impl HinfDesign {
    fn validate(&self) -> Result<f64, GainError> {
        if !(self.gamma.is_finite() && self.gamma > 1.0) {
            return Err(GainError::Gamma(self.gamma));
        }
        for (name, w) in [("W1", &self.w1), ("W2", &self.w2), ("W3", &self.w3), ("W4", &self.w4)] {
            check_positive(name, w)?;
        }
        let g2 = self.gamma * self.gamma;
        Ok(g2 / (g2 - 1.0))
    }

    /// The minimal gains of Theorem 2 for inertia diagonal `j`.
    pub fn design(&self, j: &Vector3<f64>) -> Result<HinfGains, GainError> {
        let a = self.validate()?;
        check_positive("J", j)?;
        let k_p = (self.w1 * a).map(f64::sqrt);
        let k_zeta = (self.w2 * a).map(f64::sqrt);
        let k_v = ((self.w3 + k_p * 2.0) * a).map(f64::sqrt);
        let k_eta = ((self.w4 + j.component_mul(&k_zeta) * 2.0) * a).map(f64::sqrt);
        Ok(HinfGains { k_p, k_v, k_zeta, k_eta })
    }

    /// Checks user-given gains against every condition, per axis; all violations are reported.
    pub fn check(&self, gains: &HinfGains, j: &Vector3<f64>) -> Result<(), GainError> {
        let a = self.validate()?;
        check_positive("J", j)?;
        for (name, v) in
            [("K_p", &gains.k_p), ("K_v", &gains.k_v), ("K_zeta", &gains.k_zeta), ("K_eta", &gains.k_eta)]
        {
            check_positive(name, v)?;
        }
        let shrink = 1.0 - 1.0 / (self.gamma * self.gamma);
        let mut violations = Vec::new();
        for axis in 0..3 {
            let (kp, kv, kz, ke, jj) =
                (gains.k_p[axis], gains.k_v[axis], gains.k_zeta[axis], gains.k_eta[axis], j[axis]);
            let c_p = kp * kv * shrink;
            let c_zeta = kz * ke * shrink;
            let mut require = |condition, quantity, value: f64, required: f64| {
                if value < required {
                    violations.push(Violation { condition, axis, quantity, value, required });
                }
            };
            require(Condition::Eq15, "K_p", kp, (a * self.w1[axis]).sqrt());
            require(Condition::Eq16, "K_zeta", kz, (a * self.w2[axis]).sqrt());
            require(Condition::Eq17, "K_v", kv, (a * (self.w3[axis] + 2.0 * kp)).sqrt());
            require(Condition::Eq18, "K_eta", ke, (a * (self.w4[axis] + 2.0 * jj * kz)).sqrt());
            require(Condition::PositiveTranslation, "C_p K_v", c_p * kv, kp * kp);
            require(Condition::PositiveRotation, "C_zeta K_eta", c_zeta * ke, jj * kz * kz);
        }
        if violations.is_empty() {
            Ok(())
        } else {
            Err(GainError::Violated(violations))
        }
    }
}

/// Three significant digits, without trailing noise: `3.1`, `3.46`, `0.192`, `1.2e-6`.
pub(crate) fn sig3(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let mag = x.abs().log10().floor() as i32;
    if !(-4..6).contains(&mag) {
        return format!("{x:.2e}");
    }
    let decimals = (2 - mag).max(0) as usize;
    let s = format!("{x:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    const J: Vector3<f64> = Vector3::new(4.4e-3, 4.4e-3, 8.8e-3);

    /// A way to spoil one axis of a gain set, and the conditions it must then violate.
    type Spoil = (fn(&mut HinfGains, usize), &'static [Condition]);

    #[test]
    fn default_design_matches_spec() {
        let g = HinfDesign::default().design(&J).expect("default design is valid");
        assert_relative_eq!(g.k_p, Vector3::repeat(4.0), epsilon = 1e-12);
        assert_relative_eq!(g.k_v, Vector3::repeat(4.0), epsilon = 1e-12);
        assert_relative_eq!(g.k_zeta, Vector3::repeat(2.0), epsilon = 1e-12);
        assert_relative_eq!(g.k_eta, Vector3::new(0.1918, 0.1918, 0.2455), epsilon = 1e-4);
    }

    #[test]
    fn violation_names_gain_axis_and_condition() {
        let d = HinfDesign {
            w3: Vector3::new(4.0, 4.0, 4.0),
            w1: Vector3::new(12.0, 3.0, 12.0),
            ..HinfDesign::default()
        };
        let mut g = d.design(&J).expect("valid");
        g.k_v[1] = 3.1;
        let err = d.check(&g, &J).expect_err("K_v on y is too small");
        // a = 4/3, K_p_y = 2: K_v >= sqrt(4/3 * 8) = 3.27.
        assert_eq!(err.to_string(), "K_v on y: 3.1 < 3.27 required by (17)");
    }

    #[test]
    fn bad_inputs_are_rejected() {
        for gamma in [1.0, 0.5, f64::NAN, f64::INFINITY] {
            let d = HinfDesign { gamma, ..HinfDesign::default() };
            assert!(matches!(d.design(&J), Err(GainError::Gamma(_))), "gamma {gamma}");
        }
        let d = HinfDesign { w2: Vector3::new(3.0, 0.0, 3.0), ..HinfDesign::default() };
        assert_eq!(d.design(&J).unwrap_err().to_string(), "W2 on y must be > 0, got 0");
        let d = HinfDesign { w4: Vector3::new(0.01, 0.01, f64::NAN), ..HinfDesign::default() };
        assert!(matches!(d.design(&J), Err(GainError::NotFinite { name: "W4", axis: 2, .. })));
        let bad = IbsGains { c: Vector3::new(1.0, -1.0, 1.0), ..IbsGains::default() };
        assert!(bad.validate().is_err());
    }

    fn weights() -> impl Strategy<Value = Vector3<f64>> {
        (1e-3f64..50.0, 1e-3f64..50.0, 1e-3f64..50.0).prop_map(|(a, b, c)| Vector3::new(a, b, c))
    }

    proptest! {
        #[test]
        fn designed_gains_satisfy_every_condition(
            gamma in 1.0001f64..=20.0, w1 in weights(), w2 in weights(), w3 in weights(), w4 in weights(),
        ) {
            let d = HinfDesign { gamma, w1, w2, w3, w4 };
            let g = d.design(&J).expect("valid design");
            // The designed gains sit exactly on the bounds; allow for the last-bit rounding of sqrt.
            let nudged = HinfGains {
                k_p: g.k_p * (1.0 + 1e-12),
                k_v: g.k_v * (1.0 + 4e-12),
                k_zeta: g.k_zeta * (1.0 + 1e-12),
                k_eta: g.k_eta * (1.0 + 4e-12),
            };
            prop_assert!(d.check(&nudged, &J).is_ok(), "{:?}", d.check(&nudged, &J));
        }

        #[test]
        fn each_violated_condition_is_reported(
            gamma in 1.0001f64..=20.0, w1 in weights(), w2 in weights(), w3 in weights(), w4 in weights(),
            axis in 0usize..3,
        ) {
            let d = HinfDesign { gamma, w1, w2, w3, w4 };
            let g = d.design(&J).expect("valid design");
            let cases: [Spoil; 4] = [
                (|g, i| g.k_p[i] *= 0.9, &[Condition::Eq15]),
                (|g, i| g.k_zeta[i] *= 0.9, &[Condition::Eq16]),
                (|g, i| g.k_v[i] *= 0.9, &[Condition::Eq17]),
                (|g, i| g.k_eta[i] *= 0.9, &[Condition::Eq18]),
            ];
            for (spoil, expected) in cases {
                let mut bad = g;
                spoil(&mut bad, axis);
                let Err(GainError::Violated(v)) = d.check(&bad, &J) else { panic!("not reported") };
                for c in expected {
                    prop_assert!(v.iter().any(|x| x.condition == *c && x.axis == axis), "{c:?} missing in {v:?}");
                }
            }
            // Positivity of V: shrink K_v until C_p K_v < K_p^2, i.e. K_v^2 (1 - 1/g^2) < K_p.
            let mut bad = g;
            bad.k_v[axis] = (0.5 * g.k_p[axis] / (1.0 - 1.0 / (gamma * gamma))).sqrt();
            let Err(GainError::Violated(v)) = d.check(&bad, &J) else { panic!("not reported") };
            prop_assert!(v.iter().any(|x| x.condition == Condition::PositiveTranslation && x.axis == axis));
            let mut bad = g;
            bad.k_eta[axis] = (0.5 * J[axis] * g.k_zeta[axis] / (1.0 - 1.0 / (gamma * gamma))).sqrt();
            let Err(GainError::Violated(v)) = d.check(&bad, &J) else { panic!("not reported") };
            prop_assert!(v.iter().any(|x| x.condition == Condition::PositiveRotation && x.axis == axis));
        }
    }

    #[test]
    fn sig3_formats() {
        assert_eq!(sig3(3.1), "3.1");
        assert_eq!(sig3(3.4641), "3.46");
        assert_eq!(sig3(0.19183), "0.192");
        assert_eq!(sig3(16.0), "16");
    }
}
