//! The 12-float state of MODEL.md section 1.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Vehicle state. `zeta = (phi, theta, psi)` are ZYX Euler angles; `eta` are the Euler-angle
/// rates, which the paper's simplified model uses as the rotational velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct State {
    /// Position, world frame [m].
    pub p: Vector3<f64>,
    /// Velocity, world frame [m/s].
    pub v: Vector3<f64>,
    /// Euler angles [rad].
    pub zeta: Vector3<f64>,
    /// Euler-angle rates [rad/s].
    pub eta: Vector3<f64>,
}

impl State {
    /// At rest at `p`, level, heading `psi`.
    pub fn at_rest(p: Vector3<f64>, psi_rad: f64) -> Self {
        Self { p, v: Vector3::zeros(), zeta: Vector3::new(0.0, 0.0, psi_rad), eta: Vector3::zeros() }
    }

    /// The state as 12 floats in the order p, v, zeta, eta (the log and wire order).
    pub fn to_array(&self) -> [f64; 12] {
        let mut out = [0.0; 12];
        for i in 0..3 {
            out[i] = self.p[i];
            out[3 + i] = self.v[i];
            out[6 + i] = self.zeta[i];
            out[9 + i] = self.eta[i];
        }
        out
    }

    /// Inverse of [`State::to_array`].
    pub fn from_array(a: &[f64; 12]) -> Self {
        Self {
            p: Vector3::new(a[0], a[1], a[2]),
            v: Vector3::new(a[3], a[4], a[5]),
            zeta: Vector3::new(a[6], a[7], a[8]),
            eta: Vector3::new(a[9], a[10], a[11]),
        }
    }

    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|x| x.is_finite())
    }
}

/// Time derivative of [`State`]: `p' = v`, `v'`, `zeta' = eta`, `eta'`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StateDot {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub zeta: Vector3<f64>,
    pub eta: Vector3<f64>,
}

impl State {
    /// `self + h * d`, the RK4 stage update.
    #[inline]
    pub fn advanced(&self, d: &StateDot, h: f64) -> Self {
        Self {
            p: self.p + d.p * h,
            v: self.v + d.v * h,
            zeta: self.zeta + d.zeta * h,
            eta: self.eta + d.eta * h,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_round_trip() {
        let a: [f64; 12] = core::array::from_fn(|i| i as f64 * 0.5 - 2.0);
        assert_eq!(State::from_array(&a).to_array(), a);
    }
}
