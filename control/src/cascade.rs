//! The cascade shared by both controllers (MODEL.md section 4): a desired specific-thrust vector
//! `a` (desired acceleration + g e) becomes a thrust and a desired tilt; the attitude law turns
//! the tilt and heading into torques.

use crate::AttitudeGains;
use nalgebra::Vector3;
use plant::rotation::wrap_angle;
use plant::trig::asin;

/// Tilt angles are clipped to this many radians.
pub const MAX_TILT_RAD: f64 = 0.7;
/// The thrust is divided by `max(c phi c theta, MIN_TILT_COSINE)` so it stays bounded.
pub const MIN_TILT_COSINE: f64 = 0.5;

/// Output of the translational part of the cascade.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustAndTilt {
    pub thrust_n: f64,
    pub phi_d_rad: f64,
    pub theta_d_rad: f64,
    /// Which limits cut the demand, so an integral can stop winding up against them.
    pub saturation: Saturation,
}

/// The limits of the cascade that were active at one update.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Saturation {
    /// The thrust was clipped at `4 m^ g`: more upward acceleration was asked than given.
    pub thrust_high: bool,
    /// The thrust was clipped at its floor: less than none was asked.
    pub thrust_low: bool,
    /// A desired tilt was clipped (at [`MAX_TILT_RAD`] or by the `asin` domain): the horizontal
    /// demand was larger than given.
    pub tilt: bool,
}

impl Saturation {
    /// Conditional integration (anti-windup): whether an integral whose growth raises the
    /// demand `a` on each axis may integrate the error `p_err` there. An axis is frozen only
    /// while a limit cuts its demand and the error would push the demand further into it.
    #[inline]
    pub fn integrable(&self, a: &Vector3<f64>, p_err: &Vector3<f64>) -> [bool; 3] {
        let horizontal = |i: usize| !(self.tilt && a[i] * p_err[i] > 0.0);
        let vertical = !((self.thrust_high && p_err[2] > 0.0) || (self.thrust_low && p_err[2] < 0.0));
        [horizontal(0), horizontal(1), vertical]
    }
}

/// ```text
/// f       = m^ a_z / max(c phi c theta, 0.5)          clipped to [1e-6, 4 m^ g]
/// u_x     = m^ a_x / f,   u_y = m^ a_y / f
/// phi_d   = asin(clip(u_x s psi - u_y c psi))
/// theta_d = asin(clip((u_x c psi + u_y s psi) / c phi_d))
/// ```
/// `cos_phi_cos_theta`, `sin_psi`, `cos_psi` are of the vehicle's own measured attitude; the
/// arcsines are [`plant::trig::asin`] (the batched core's lanes compute the same bits).
#[inline]
pub fn thrust_and_tilt(
    a: &Vector3<f64>,
    mass_kg: f64,
    gravity_mps2: f64,
    cos_phi_cos_theta: f64,
    sin_psi: f64,
    cos_psi: f64,
) -> ThrustAndTilt {
    let (thrust_min_n, thrust_max_n) = (1e-6, 4.0 * mass_kg * gravity_mps2);
    let demand_n = mass_kg * a[2] / cos_phi_cos_theta.max(MIN_TILT_COSINE);
    let thrust_n = demand_n.clamp(thrust_min_n, thrust_max_n);
    let u_x = mass_kg * a[0] / thrust_n;
    let u_y = mass_kg * a[1] / thrust_n;
    let s_phi = (u_x * sin_psi - u_y * cos_psi).clamp(-1.0, 1.0);
    let phi_d = asin(s_phi);
    // cos(asin(s)) = sqrt(1 - s^2), cheaper than a cosine; past the tilt limit use the limit's.
    let phi_clipped = phi_d.abs() > MAX_TILT_RAD;
    let (phi_d, cos_phi_d) = if phi_d.abs() <= MAX_TILT_RAD {
        (phi_d, (1.0 - s_phi * s_phi).sqrt())
    } else {
        (phi_d.signum() * MAX_TILT_RAD, MAX_TILT_RAD.cos())
    };
    let theta_raw = (u_x * cos_psi + u_y * sin_psi) / cos_phi_d;
    let theta_d = asin(theta_raw.clamp(-1.0, 1.0)).clamp(-MAX_TILT_RAD, MAX_TILT_RAD);
    let saturation = Saturation {
        thrust_high: demand_n > thrust_max_n,
        thrust_low: demand_n < thrust_min_n,
        tilt: phi_clipped || theta_raw.abs() > MAX_TILT_RAD.sin(),
    };
    ThrustAndTilt { thrust_n, phi_d_rad: phi_d, theta_d_rad: theta_d, saturation }
}

/// Attitude errors `zeta~ = [phi_d - phi, theta_d - theta, wrap(psi_d - psi)]`.
#[inline]
pub fn attitude_error(zeta_d: &Vector3<f64>, zeta: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(zeta_d[0] - zeta[0], zeta_d[1] - zeta[1], wrap_angle(zeta_d[2] - zeta[2]))
}

/// `tau = K_zeta zeta~ + K_eta eta~ + G(eta)`, with `eta_d = 0` so `eta~ = -eta`. The `G` term
/// cancels the gyroscopic torque at the measured rates and rotor residual.
#[inline]
pub fn attitude_torque(
    gains: &AttitudeGains,
    zeta_err: &Vector3<f64>,
    eta: &Vector3<f64>,
    omega_r_rad_s: f64,
    rotor_inertia_kg_m2: f64,
) -> Vector3<f64> {
    gains.k_zeta.component_mul(zeta_err) - gains.k_eta.component_mul(eta)
        + plant::gyroscopic_torque(eta, omega_r_rad_s, rotor_inertia_kg_m2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn level_hover_needs_weight_and_no_tilt() {
        let a = Vector3::new(0.0, 0.0, 9.81);
        let out = thrust_and_tilt(&a, 0.5, 9.81, 1.0, 0.0, 1.0);
        assert_relative_eq!(out.thrust_n, 4.905, epsilon = 1e-12);
        assert_eq!((out.phi_d_rad, out.theta_d_rad), (0.0, 0.0));
    }

    #[test]
    fn applied_force_equals_m_a_once_the_tilt_is_reached() {
        // At the fixed point where the measured tilt equals the desired one, f R e = m a.
        for psi in [0.0f64, 0.5, -2.0] {
            let a = Vector3::new(1.2, -0.7, 9.81);
            let mut cos_tilt = 1.0;
            let mut out = thrust_and_tilt(&a, 0.5, 9.81, cos_tilt, psi.sin(), psi.cos());
            for _ in 0..60 {
                cos_tilt = out.phi_d_rad.cos() * out.theta_d_rad.cos();
                out = thrust_and_tilt(&a, 0.5, 9.81, cos_tilt, psi.sin(), psi.cos());
            }
            let r = plant::rotation::rotation(&Vector3::new(out.phi_d_rad, out.theta_d_rad, psi));
            let force = r.column(2).into_owned() * out.thrust_n;
            assert_relative_eq!(force, a * 0.5, epsilon = 1e-9);
        }
    }

    #[test]
    fn tilt_and_thrust_are_clipped() {
        let out = thrust_and_tilt(&Vector3::new(100.0, 0.0, 1.0), 0.5, 9.81, 1.0, 0.0, 1.0);
        assert_eq!(out.theta_d_rad, MAX_TILT_RAD);
        assert_eq!(out.saturation, Saturation { tilt: true, ..Saturation::default() });
        let out = thrust_and_tilt(&Vector3::new(0.0, 0.0, -5.0), 0.5, 9.81, 1.0, 0.0, 1.0);
        assert_eq!(out.thrust_n, 1e-6);
        assert_eq!(out.saturation, Saturation { thrust_low: true, ..Saturation::default() });
        let out = thrust_and_tilt(&Vector3::new(0.0, 0.0, 500.0), 0.5, 9.81, 1.0, 0.0, 1.0);
        assert_eq!(out.thrust_n, 4.0 * 0.5 * 9.81);
        assert_eq!(out.saturation, Saturation { thrust_high: true, ..Saturation::default() });
        let out = thrust_and_tilt(&Vector3::new(1.0, -1.0, 9.81), 0.5, 9.81, 1.0, 0.3, 0.95);
        assert_eq!(out.saturation, Saturation::default());
    }

    #[test]
    fn only_an_axis_pushing_into_its_limit_stops_integrating() {
        let tilt = Saturation { tilt: true, ..Saturation::default() };
        let a = Vector3::new(8.0, -1.0, 9.81);
        // x asks for more of what is cut; y's error would reduce its demand; z is not cut.
        assert_eq!(tilt.integrable(&a, &Vector3::new(1.0, 1.0, 1.0)), [false, true, true]);
        assert_eq!(tilt.integrable(&a, &Vector3::new(-1.0, -1.0, 1.0)), [true, false, true]);
        let high = Saturation { thrust_high: true, ..Saturation::default() };
        assert_eq!(high.integrable(&a, &Vector3::new(1.0, 1.0, 1.0)), [true, true, false]);
        assert_eq!(high.integrable(&a, &Vector3::new(1.0, 1.0, -1.0)), [true, true, true]);
        let low = Saturation { thrust_low: true, ..Saturation::default() };
        assert_eq!(low.integrable(&a, &Vector3::new(0.0, 0.0, -1.0)), [true, true, false]);
    }

    #[test]
    fn yaw_error_wraps() {
        let e = attitude_error(&Vector3::new(0.0, 0.0, 3.1), &Vector3::new(0.0, 0.0, -3.1));
        assert_relative_eq!(e[2], 6.2 - std::f64::consts::TAU, epsilon = 1e-12);
    }
}
