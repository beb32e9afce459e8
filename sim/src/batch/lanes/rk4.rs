//! The plant's RK4 pieces of every lane: the derivative (`plant::dynamics::derivative_fast`)
//! and a stage with its attitude trig shifted by a series (`plant::EulerTrig::shifted`).

// Lane loops index several arrays with the same lane (and axis) index (see `lanes`).
#![allow(clippy::needless_range_loop)]

use super::{Applied, Plant, St, L3, LANES};
use nalgebra::Vector3;
use plant::EulerTrig;

/// Below this attitude shift an RK4 stage moves the trig by a series (`plant::dynamics`).
const SMALL_ANGLE_RAD: f64 = 0.05;
const TINY_ANGLE_RAD: f64 = 2e-3;

/// `plant::dynamics::small_sin_cos`, both branches evaluated and the scalar one's chosen.
#[inline(always)]
fn small_sin_cos(x: f64) -> (f64, f64) {
    let x2 = x * x;
    let s_tiny = x * (1.0 - x2 * (1.0 / 6.0) * (1.0 - x2 * (1.0 / 20.0)));
    let c_tiny = 1.0 - x2 * 0.5 * (1.0 - x2 * (1.0 / 12.0));
    let s = x
        * (1.0
            - x2 * (1.0 / 6.0)
                * (1.0 - x2 * (1.0 / 20.0) * (1.0 - x2 * (1.0 / 42.0) * (1.0 - x2 * (1.0 / 72.0)))));
    let c =
        1.0 - x2 * 0.5 * (1.0 - x2 * (1.0 / 12.0) * (1.0 - x2 * (1.0 / 30.0) * (1.0 - x2 * (1.0 / 56.0))));
    if x.abs() < TINY_ANGLE_RAD {
        (s_tiny, c_tiny)
    } else {
        (s, c)
    }
}

/// `plant::dynamics::derivative_fast`, lane by lane: `v'` and `eta'` into `dv`, `deta` (the
/// other halves, `p' = v` and `zeta' = eta`, are the state's own).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn derivative(
    eta: &L3,
    sin: &L3,
    cos: &L3,
    act: &Applied<'_>,
    dist: &Dist,
    pl: &Plant,
    dv: &mut L3,
    deta: &mut L3,
) {
    for i in 0..LANES {
        let (sf, cf, st, ct, sp, cp) = (sin[0][i], cos[0][i], sin[1][i], cos[1][i], sin[2][i], cos[2][i]);
        let dir = [cp * st * cf + sp * sf, sp * st * cf - cp * sf, ct * cf];
        for a in 0..3 {
            dv[a][i] = (dir[a] * act.thrust[i] + dist.force[a][i]) * pl.inv_mass[i];
        }
        dv[2][i] -= pl.gravity[i];
        let e = [eta[0][i], eta[1][i], eta[2][i]];
        let je = [pl.inertia[0][i] * e[0], pl.inertia[1][i] * e[1], pl.inertia[2][i] * e[2]];
        let cross = [e[1] * je[2] - e[2] * je[1], e[2] * je[0] - e[0] * je[2], e[0] * je[1] - e[1] * je[0]];
        let k = pl.rotor_inertia[i] * act.omega_r[i];
        let gyro = [k * e[1], -k * e[0], 0.0];
        for a in 0..3 {
            let rhs = act.torque[a][i] - cross[a] - gyro[a] + dist.torque[a][i];
            deta[a][i] = rhs * pl.inv_inertia[a][i];
        }
    }
}

/// An RK4 stage into `n`, `s`, `c`: `x + h d` with `d = (d_p, d_v, d_zeta, d_eta)`, and the
/// trig of its attitude shifted from `x`'s (`plant::EulerTrig::shifted`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn stage(x: &St, sin: &L3, cos: &L3, d: [&L3; 4], h: f64, n: &mut St, s: &mut L3, c: &mut L3) {
    let [d_p, d_v, d_zeta, d_eta] = d;
    let mut large = [false; LANES];
    let mut amax = [0.0f64; LANES];
    for a in 0..3 {
        for i in 0..LANES {
            n.p[a][i] = x.p[a][i] + d_p[a][i] * h;
            n.v[a][i] = x.v[a][i] + d_v[a][i] * h;
            n.zeta[a][i] = x.zeta[a][i] + d_zeta[a][i] * h;
            n.eta[a][i] = x.eta[a][i] + d_eta[a][i] * h;
            let delta = d_zeta[a][i] * h;
            // nalgebra's amax: |d0| max |d1| max |d2| (NaN-ignoring `max`).
            amax[i] = if a == 0 { delta.abs() } else { amax[i].max(delta.abs()) };
            let (sd, cd) = small_sin_cos(delta);
            s[a][i] = sin[a][i] * cd + cos[a][i] * sd;
            c[a][i] = cos[a][i] * cd - sin[a][i] * sd;
        }
    }
    for i in 0..LANES {
        large[i] = amax[i] > SMALL_ANGLE_RAD;
    }
    // Rare: one test of all lanes, then per lane only when some lane turns that fast.
    if !large.contains(&true) {
        return;
    }
    for i in 0..LANES {
        if large[i] {
            let zeta = Vector3::new(
                x.zeta[0][i] + d_zeta[0][i] * h,
                x.zeta[1][i] + d_zeta[1][i] * h,
                x.zeta[2][i] + d_zeta[2][i] * h,
            );
            let t = EulerTrig::of(&zeta);
            for a in 0..3 {
                s[a][i] = t.sin[a];
                c[a][i] = t.cos[a];
            }
        }
    }
}

/// The disturbance held over one step in every lane (`Outcomes::force`, `dist_torque`).
#[derive(Clone, Copy)]
pub(super) struct Dist<'a> {
    pub force: &'a L3,
    pub torque: &'a L3,
}
