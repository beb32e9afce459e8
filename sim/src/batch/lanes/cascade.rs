//! The translational cascade of every lane: `control::cascade::thrust_and_tilt` and hinf-i's
//! disturbance observer, operation for operation.

// Lane loops index several arrays with the same lane (and axis) index (see `lanes`).
#![allow(clippy::needless_range_loop)]

use super::{Ctrl, L, L3, LANES, Z};
use control::cascade::{thrust_and_tilt, MAX_TILT_RAD, MIN_TILT_COSINE};
use control::hinf_i::{adapt_thrust_to_mass, MAX_ESTIMATE_MPS2};
use nalgebra::Vector3;
use plant::trig::asin_lanes;

/// `control::cascade::thrust_and_tilt` of every lane, operation for operation, without the
/// saturation flags (only the protected IBS reads them): thrust, `phi_d`, `theta_d`. The
/// divisions, clips and both `asin` ([`plant::trig::asin_lanes`]) run in lane loops. A
/// lane whose roll demand passes the tilt limit (or is not a number), or whose thrust bounds are
/// out of order (the scalar `clamp` panics), is the scalar function's, which it calls.
#[inline(always)]
pub(in crate::batch) fn thrust_and_tilt_lanes(
    a: &L3,
    mass: &L,
    gravity: &L,
    cos_tilt: &L,
    sin_psi: &L,
    cos_psi: &L,
) -> [L; 3] {
    const THRUST_MIN_N: f64 = 1e-6;
    let (mut thrust, mut u_x, mut u_y, mut s_phi) = (Z, Z, Z, Z);
    let mut scalar = [false; LANES];
    for i in 0..LANES {
        let thrust_max = 4.0 * mass[i] * gravity[i];
        let demand = mass[i] * a[2][i] / cos_tilt[i].max(MIN_TILT_COSINE);
        // `clamp(THRUST_MIN_N, thrust_max)` where the bounds are in order.
        scalar[i] = thrust_max < THRUST_MIN_N || thrust_max.is_nan();
        let low = if demand < THRUST_MIN_N { THRUST_MIN_N } else { demand };
        thrust[i] = if low > thrust_max { thrust_max } else { low };
        u_x[i] = mass[i] * a[0][i] / thrust[i];
        u_y[i] = mass[i] * a[1][i] / thrust[i];
        s_phi[i] = (u_x[i] * sin_psi[i] - u_y[i] * cos_psi[i]).clamp(-1.0, 1.0);
    }
    let phi = asin_lanes(&s_phi);
    let mut sin_theta = Z;
    for i in 0..LANES {
        scalar[i] |= phi[i].abs() > MAX_TILT_RAD || phi[i].is_nan();
        let cos_phi_d = (1.0 - s_phi[i] * s_phi[i]).sqrt();
        sin_theta[i] = ((u_x[i] * cos_psi[i] + u_y[i] * sin_psi[i]) / cos_phi_d).clamp(-1.0, 1.0);
    }
    let mut theta = asin_lanes(&sin_theta);
    for i in 0..LANES {
        theta[i] = theta[i].clamp(-MAX_TILT_RAD, MAX_TILT_RAD);
    }
    let mut out = [thrust, phi, theta];
    for i in (0..LANES).filter(|&i| scalar[i]) {
        let demand = Vector3::new(a[0][i], a[1][i], a[2][i]);
        let tt = thrust_and_tilt(&demand, mass[i], gravity[i], cos_tilt[i], sin_psi[i], cos_psi[i]);
        out[0][i] = tt.thrust_n;
        out[1][i] = tt.phi_d_rad;
        out[2][i] = tt.theta_d_rad;
    }
    out
}

/// `control::hinf_i::DisturbanceObserver::update` of every lane, into `c.estimate`.
#[inline(always)]
pub(super) fn observer_update(c: &mut Ctrl, v: &L3) {
    for i in 0..LANES {
        if !c.observed[i] {
            continue;
        }
        for ax in 0..3 {
            let e3g = if ax == 2 { 1.0 * c.gravity[i] } else { 0.0 * c.gravity[i] };
            let measured =
                (v[ax][i] - c.v_prev[ax][i]) / c.dt[i] - c.applied[ax][i] * c.thrust_to_mass[i] + e3g;
            let est = c.estimate[ax][i] + c.alpha[ax][i] * (measured - c.estimate[ax][i]);
            c.estimate[ax][i] = est.clamp(-MAX_ESTIMATE_MPS2, MAX_ESTIMATE_MPS2);
        }
        let lane = |x: &L3| Vector3::new(x[0][i], x[1][i], x[2][i]);
        let (phi, estimate) = (lane(&c.applied), lane(&c.estimate));
        c.thrust_to_mass[i] =
            adapt_thrust_to_mass(c.thrust_to_mass[i], &phi, &estimate, c.gravity[i], c.dt[i]);
    }
}
