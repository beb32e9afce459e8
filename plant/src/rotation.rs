//! Rotations. `R(zeta) = Rz(psi) Ry(theta) Rx(phi)` maps body to world (MODEL.md section 1).
//! Sines and cosines are [`crate::trig`]'s, as everywhere in the flight core.

use crate::trig::sin_cos;
use nalgebra::{Matrix3, Vector3};

/// The full rotation matrix printed in the paper.
pub fn rotation(zeta: &Vector3<f64>) -> Matrix3<f64> {
    let (sf, cf) = sin_cos(zeta[0]);
    let (st, ct) = sin_cos(zeta[1]);
    let (sp, cp) = sin_cos(zeta[2]);
    Matrix3::new(
        cp * ct,
        cp * st * sf - sp * cf,
        cp * st * cf + sp * sf,
        sp * ct,
        sp * st * sf + cp * cf,
        sp * st * cf - cp * sf,
        -st,
        ct * sf,
        ct * cf,
    )
}

/// Third column of `R(zeta)`, the thrust direction in the world frame, from precomputed
/// sines and cosines (the hot path computes them once per stage).
#[inline]
pub fn thrust_direction(sf: f64, cf: f64, st: f64, ct: f64, sp: f64, cp: f64) -> Vector3<f64> {
    Vector3::new(cp * st * cf + sp * sf, sp * st * cf - cp * sf, ct * cf)
}

/// Heading frame `Rz(psi)`.
pub fn rz(psi_rad: f64) -> Matrix3<f64> {
    let (s, c) = sin_cos(psi_rad);
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// `d Rz / d psi`.
pub fn rz_prime(psi_rad: f64) -> Matrix3<f64> {
    let (s, c) = sin_cos(psi_rad);
    Matrix3::new(-s, -c, 0.0, c, -s, 0.0, 0.0, 0.0, 0.0)
}

/// `d^2 Rz / d psi^2`.
pub fn rz_second(psi_rad: f64) -> Matrix3<f64> {
    let (s, c) = sin_cos(psi_rad);
    Matrix3::new(-c, s, 0.0, -s, -c, 0.0, 0.0, 0.0, 0.0)
}

/// Wraps an angle to `(-pi, pi]`.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if a > -PI && a <= PI {
        return a;
    }
    let r = (a + PI).rem_euclid(TAU) - PI;
    if r == -PI {
        PI
    } else {
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn rotation_is_orthonormal(phi in -3.2f64..3.2, theta in -3.2f64..3.2, psi in -7.0f64..7.0) {
            let r = rotation(&Vector3::new(phi, theta, psi));
            let should_be_identity = r.transpose() * r;
            for i in 0..3 {
                for j in 0..3 {
                    let want = if i == j { 1.0 } else { 0.0 };
                    prop_assert!((should_be_identity[(i, j)] - want).abs() < 1e-12);
                }
            }
            prop_assert!((r.determinant() - 1.0).abs() < 1e-12);
        }

        #[test]
        fn third_column_is_thrust_direction(phi in -1.5f64..1.5, theta in -1.5f64..1.5, psi in -3.0f64..3.0) {
            let r = rotation(&Vector3::new(phi, theta, psi));
            let (sf, cf) = sin_cos(phi);
            let (st, ct) = sin_cos(theta);
            let (sp, cp) = sin_cos(psi);
            let col = thrust_direction(sf, cf, st, ct, sp, cp);
            prop_assert!((r.column(2) - col).norm() < 1e-15);
        }

        #[test]
        fn wrap_lands_in_half_open_interval(a in -100.0f64..100.0) {
            let w = wrap_angle(a);
            prop_assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            prop_assert!(((a - w) / std::f64::consts::TAU).fract().abs() < 1e-9
                || (1.0 - ((a - w) / std::f64::consts::TAU).fract().abs()) < 1e-9);
        }
    }

    #[test]
    fn rotation_is_zyx_product() {
        let (phi, theta, psi) = (0.3f64, -0.2f64, 1.1f64);
        let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, phi.cos(), -phi.sin(), 0.0, phi.sin(), phi.cos());
        let ry = Matrix3::new(theta.cos(), 0.0, theta.sin(), 0.0, 1.0, 0.0, -theta.sin(), 0.0, theta.cos());
        assert_relative_eq!(rotation(&Vector3::new(phi, theta, psi)), rz(psi) * ry * rx, epsilon = 1e-15);
    }

    #[test]
    fn rz_derivatives_match_finite_differences() {
        let psi = 0.7;
        let h = 1e-6;
        let fd1 = (rz(psi + h) - rz(psi - h)) / (2.0 * h);
        let fd2 = (rz_prime(psi + h) - rz_prime(psi - h)) / (2.0 * h);
        assert_relative_eq!(fd1, rz_prime(psi), epsilon = 1e-9);
        assert_relative_eq!(fd2, rz_second(psi), epsilon = 1e-9);
    }
}
