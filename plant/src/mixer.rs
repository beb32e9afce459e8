//! Plus-configuration rotor mixer (MODEL.md section 1).
//!
//! `f = kf (W1+W2+W3+W4)`, `tau_x = l kf (W4-W2)`, `tau_y = l kf (W3-W1)`,
//! `tau_z = kd (-W1+W2-W3+W4)` with `Wi = wi^2`. A command that would need a negative `Wi` is
//! clipped at 0, so what is applied can differ from what was asked: the plant always integrates
//! the applied values.

use crate::VehicleParams;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// What a controller asks for.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Command {
    pub thrust_n: f64,
    pub torque_nm: Vector3<f64>,
}

/// What the rotors apply over one step.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Actuation {
    pub thrust_n: f64,
    pub torque_nm: Vector3<f64>,
    /// Rotor residual `Omega_r = -w1 + w2 - w3 + w4` [rad/s] for the gyroscopic term.
    pub omega_r_rad_s: f64,
    /// Rotor speeds `w1..w4` [rad/s].
    pub rotor_rad_s: [f64; 4],
}

/// Inverts the mixer for `cmd`, clips each `Wi` at 0 and returns the applied actuation.
pub fn mix(cmd: &Command, params: &VehicleParams) -> Actuation {
    let kf = params.kf_n_s2;
    let kd = params.kd_nm_s2;
    let lkf = params.arm_m * kf;
    let s = cmd.thrust_n / kf; // W1+W2+W3+W4
    let a = cmd.torque_nm[0] / lkf; // W4-W2
    let b = cmd.torque_nm[1] / lkf; // W3-W1
    let c = cmd.torque_nm[2] / kd; // -W1+W2-W3+W4
    let odd = 0.5 * (s - c); // W1+W3
    let even = 0.5 * (s + c); // W2+W4
    let w_sq = [
        (0.5 * (odd - b)).max(0.0),
        (0.5 * (even - a)).max(0.0),
        (0.5 * (odd + b)).max(0.0),
        (0.5 * (even + a)).max(0.0),
    ];
    let w = [w_sq[0].sqrt(), w_sq[1].sqrt(), w_sq[2].sqrt(), w_sq[3].sqrt()];
    Actuation {
        thrust_n: kf * (w_sq[0] + w_sq[1] + w_sq[2] + w_sq[3]),
        torque_nm: Vector3::new(
            lkf * (w_sq[3] - w_sq[1]),
            lkf * (w_sq[2] - w_sq[0]),
            kd * (-w_sq[0] + w_sq[1] - w_sq[2] + w_sq[3]),
        ),
        omega_r_rad_s: -w[0] + w[1] - w[2] + w[3],
        rotor_rad_s: w,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn hover_is_about_641_rad_s_per_rotor() {
        let p = VehicleParams::TABLE_I;
        let act = mix(&Command { thrust_n: p.hover_thrust_n(), torque_nm: Vector3::zeros() }, &p);
        for w in act.rotor_rad_s {
            assert!((w - 641.5).abs() < 0.5, "{w}");
        }
        assert_eq!(act.omega_r_rad_s, 0.0);
    }

    #[test]
    fn feasible_command_is_applied_exactly() {
        let p = VehicleParams::TABLE_I;
        let cmd = Command { thrust_n: 5.2, torque_nm: Vector3::new(0.01, -0.02, 0.003) };
        let act = mix(&cmd, &p);
        assert_relative_eq!(act.thrust_n, cmd.thrust_n, epsilon = 1e-12);
        assert_relative_eq!(act.torque_nm, cmd.torque_nm, epsilon = 1e-12);
        assert!(act.omega_r_rad_s != 0.0);
    }

    #[test]
    fn infeasible_command_is_clipped_not_negative() {
        let p = VehicleParams::TABLE_I;
        let act = mix(&Command { thrust_n: 0.1, torque_nm: Vector3::new(1.0, 0.0, 0.0) }, &p);
        assert!(act.rotor_rad_s.iter().all(|w| *w >= 0.0));
        assert!(act.torque_nm[0] < 1.0);
    }
}
