//! One vehicle slot of [`LANES`] worlds, struct of arrays: the plant (mixer, RK4, ground), the
//! controller (H-infinity, both IBS, hinf-i) and the disturbance sample, lane by lane.
//!
//! Every expression repeats the scalar one of `plant` and `control` operation for operation and
//! in the same order (no FMA: Rust never contracts `a * b + c`), so each lane computes the bits
//! `sim::fleet::Agent::step` computes. The attitude's `sin_cos` is the same libm call per lane,
//! and the cascade (two `asin`, the clips) is `control::cascade::thrust_and_tilt` itself per
//! lane; everything else is a loop over lanes that the compiler vectorises. Rare branches (a
//! large RK4 attitude shift, ground contact, a non-finite command) run per lane.

// Lane loops index several arrays with the same lane (and axis) index: iterators over zipped
// arrays would hide the struct-of-arrays shape the vectoriser needs to see.
#![allow(clippy::needless_range_loop)]

use super::LANES;
use control::cascade::{thrust_and_tilt, Saturation, MAX_TILT_RAD, MIN_TILT_COSINE};
use control::controller::MIN_COMPENSATED_THRUST;
use control::hinf_i::{
    adapt_thrust_to_mass, attitude_rate_feedforward, torque_within_rotors, MAX_ESTIMATE_MPS2,
};
use control::Law;
use nalgebra::Vector3;
use plant::rotation::wrap_angle;
use plant::{DisturbanceModel, EulerTrig};

pub(crate) type L = [f64; LANES];
pub(crate) type L3 = [L; 3];

const Z: L = [0.0; LANES];
const Z3: L3 = [Z; 3];

/// Below this attitude shift an RK4 stage moves the trig by a series (`plant::dynamics`).
const SMALL_ANGLE_RAD: f64 = 0.05;
const TINY_ANGLE_RAD: f64 = 2e-3;

/// Which translational law a slot flies (the same in every lane of a block).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum LawKind {
    Hinf,
    Ibs,
    IbsUnprotected,
    HinfI,
}

impl LawKind {
    pub(crate) fn of(law: &Law) -> Self {
        match law {
            Law::Hinf(_) => Self::Hinf,
            Law::Ibs(_) => Self::Ibs,
            Law::IbsUnprotected(_) => Self::IbsUnprotected,
            Law::HinfI(_) => Self::HinfI,
        }
    }
}

/// The target of every lane at one step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Targets {
    pub p: L3,
    pub v: L3,
    pub a: L3,
    pub psi: L,
}

impl Default for Targets {
    fn default() -> Self {
        Self { p: Z3, v: Z3, a: Z3, psi: Z }
    }
}

/// What one step produced in every lane (the fields of `sim::fleet::StepOutcome`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Outcomes {
    /// State at `t_k`.
    pub x: St,
    /// Sines and cosines of `zeta` (shared with the metrics' `R e`).
    pub sin: L3,
    pub cos: L3,
    pub thrust_cmd: L,
    pub torque_cmd: L3,
    pub specific_thrust: L3,
    pub zeta_d: L3,
    pub p_err: L3,
    pub v_err: L3,
    pub zeta_err: L3,
    pub thrust: L,
    pub torque: L3,
    pub omega_r: L,
    pub rotor: [L; 4],
    /// The derivative at `t_k` (its `p'` and `zeta'` are `v` and `eta`).
    pub dv: L3,
    pub deta: L3,
    pub force: L3,
    pub dist_torque: L3,
    pub fault: [bool; LANES],
}

impl Default for Outcomes {
    fn default() -> Self {
        Self {
            x: ST0,
            sin: Z3,
            cos: Z3,
            thrust_cmd: Z,
            torque_cmd: Z3,
            specific_thrust: Z3,
            zeta_d: Z3,
            p_err: Z3,
            v_err: Z3,
            zeta_err: Z3,
            thrust: Z,
            torque: Z3,
            omega_r: Z,
            rotor: [Z; 4],
            dv: Z3,
            deta: Z3,
            force: Z3,
            dist_torque: Z3,
            fault: [false; LANES],
        }
    }
}

/// The applied actuation of every lane.
#[derive(Clone, Copy)]
struct Applied {
    thrust: L,
    torque: L3,
    omega_r: L,
    rotor: [L; 4],
}

/// Mixer coefficients of every lane.
#[derive(Clone, Copy, Default)]
pub(crate) struct MixerLanes {
    pub kf: L,
    pub kd: L,
    /// `arm * kf`.
    pub lkf: L,
}

/// `plant::mix`, lane by lane.
#[inline(always)]
fn mix(thrust_cmd: &L, torque_cmd: &L3, m: &MixerLanes) -> Applied {
    let mut out = Applied { thrust: Z, torque: Z3, omega_r: Z, rotor: [Z; 4] };
    for i in 0..LANES {
        let (kf, kd, lkf) = (m.kf[i], m.kd[i], m.lkf[i]);
        let s = thrust_cmd[i] / kf;
        let a = torque_cmd[0][i] / lkf;
        let b = torque_cmd[1][i] / lkf;
        let c = torque_cmd[2][i] / kd;
        let odd = 0.5 * (s - c);
        let even = 0.5 * (s + c);
        let w0 = (0.5 * (odd - b)).max(0.0);
        let w1 = (0.5 * (even - a)).max(0.0);
        let w2 = (0.5 * (odd + b)).max(0.0);
        let w3 = (0.5 * (even + a)).max(0.0);
        let (r0, r1, r2, r3) = (w0.sqrt(), w1.sqrt(), w2.sqrt(), w3.sqrt());
        out.thrust[i] = kf * (w0 + w1 + w2 + w3);
        out.torque[0][i] = lkf * (w3 - w1);
        out.torque[1][i] = lkf * (w2 - w0);
        out.torque[2][i] = kd * (-w0 + w1 - w2 + w3);
        out.omega_r[i] = -r0 + r1 - r2 + r3;
        out.rotor[0][i] = r0;
        out.rotor[1][i] = r1;
        out.rotor[2][i] = r2;
        out.rotor[3][i] = r3;
    }
    out
}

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

/// A state of every lane.
#[derive(Debug, Clone, Copy)]
pub(crate) struct St {
    pub p: L3,
    pub v: L3,
    pub zeta: L3,
    pub eta: L3,
}

const ST0: St = St { p: Z3, v: Z3, zeta: Z3, eta: Z3 };

/// The true parameters of every lane, with the reciprocals `plant::dynamics` uses.
#[derive(Clone, Copy, Default)]
pub(crate) struct Plant {
    pub gravity: L,
    pub inertia: L3,
    pub inv_mass: L,
    pub inv_inertia: L3,
    pub rotor_inertia: L,
    pub hover_thrust: L,
    pub mixer: MixerLanes,
}

/// `plant::dynamics::derivative_fast`, lane by lane: `v'` and `eta'` into `dv`, `deta` (the
/// other halves, `p' = v` and `zeta' = eta`, are the state's own).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn derivative(
    eta: &L3,
    sin: &L3,
    cos: &L3,
    act: &Applied,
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
fn stage(x: &St, sin: &L3, cos: &L3, d: [&L3; 4], h: f64, n: &mut St, s: &mut L3, c: &mut L3) {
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
struct Dist<'a> {
    force: &'a L3,
    torque: &'a L3,
}

/// The controller of every lane: gains, nominal model and state.
#[derive(Clone, Default)]
pub(crate) struct Ctrl {
    pub k_p: L3,
    pub k_v: L3,
    pub ibs_b: L3,
    pub ibs_c: L3,
    pub ibs_k: L3,
    pub k_zeta: L3,
    pub k_eta: L3,
    /// hinf-i's `1 - exp(-L dt)` per axis, computed as the scalar observer does.
    pub alpha: L3,
    pub dt: L,
    pub mass: L,
    pub gravity: L,
    pub rotor_inertia: L,
    pub nominal_mixer: MixerLanes,
    /// Hover thrust of the nominal model, flown when a command is not finite.
    pub hover: L,
    pub integral: L3,
    pub estimate: L3,
    /// hinf-i's thrust-to-mass estimate `beta^` (1 at the start, as the scalar observer's).
    pub thrust_to_mass: L,
    /// hinf-i: the thrust floor raised the vertical demand at this step.
    pub floored: [bool; LANES],
    pub observed: [bool; LANES],
    pub v_prev: L3,
    /// hinf-i's nominal specific thrust `(f / m^) R e` applied after `v_prev`.
    pub applied: L3,
    /// hinf-i: the previous step's `zeta_d` (for the attitude-rate feedforward), once there is one.
    pub zeta_d_prev: L3,
    pub has_zeta_d_prev: [bool; LANES],
}

/// One vehicle slot of a block: plant, controller, disturbance model of every lane.
pub(crate) struct Slot {
    pub law: LawKind,
    pub p: L3,
    pub v: L3,
    pub zeta: L3,
    pub eta: L3,
    /// The rotor residual the rotors spin at (the last applied actuation's).
    pub omega_r: L,
    pub plant: Plant,
    pub ctrl: Ctrl,
    pub disturbance: Vec<DisturbanceModel>,
    /// Per lane, what `disturbance[i].force_at` derives from its model and `dt` (built at the
    /// first step, again if `dt` changes).
    pub forcing: Vec<Forcing>,
    /// The first lane whose disturbance model equals lane `i`'s: its force is lane `i`'s.
    pub same: [usize; LANES],
    /// Which of the block's distinct attitude sinusoids lane `i` feels, if any.
    pub attitude_id: [Option<usize>; LANES],
}

impl Slot {
    /// One step at index `k` of every lane against `t`, written into `out`.
    #[inline(always)]
    pub fn step(&mut self, k: u64, dt_s: f64, attitude: &[f64], t: &Targets, out: &mut Outcomes) {
        self.sample(k, dt_s, attitude, out);
        for i in 0..LANES {
            for a in 0..3 {
                let (s, c) = self.zeta[a][i].sin_cos();
                out.sin[a][i] = s;
                out.cos[a][i] = c;
            }
        }
        out.x = St { p: self.p, v: self.v, zeta: self.zeta, eta: self.eta };
        self.control(t, out);
        for i in 0..LANES {
            let finite = out.thrust_cmd[i].is_finite()
                && out.torque_cmd[0][i].is_finite()
                && out.torque_cmd[1][i].is_finite()
                && out.torque_cmd[2][i].is_finite();
            out.fault[i] = !finite;
            if !finite {
                out.thrust_cmd[i] = self.ctrl.hover[i];
                for a in 0..3 {
                    out.torque_cmd[a][i] = 0.0;
                }
            }
        }
        let act = mix(&out.thrust_cmd, &out.torque_cmd, &self.plant.mixer);
        self.integrate(&act, dt_s, out);
        out.thrust = act.thrust;
        out.torque = act.torque;
        out.omega_r = act.omega_r;
        out.rotor = act.rotor;
        self.omega_r = act.omega_r;
    }

    /// The disturbance of every lane: the force per lane (or copied from an equal model's
    /// lane), the attitude torque from `attitude`, the block's values of its distinct
    /// sinusoids at this step (`attitude_id` says which is whose).
    #[inline(always)]
    /// Written into `out` where the derivatives read it (a copy would read the lanes' scalar
    /// stores back as vectors at once, which the store buffer cannot forward).
    fn sample(&mut self, k: u64, dt_s: f64, attitude: &[f64], out: &mut Outcomes) {
        let d = &mut *out;
        for i in 0..LANES {
            let j = self.same[i];
            let f = if j < i {
                [d.force[0][j], d.force[1][j], d.force[2][j]]
            } else {
                let model = &self.disturbance[i];
                let forcing = &mut self.forcing[i];
                if forcing.dt_bits != Some(dt_s.to_bits()) {
                    *forcing = Forcing::new(model, dt_s);
                }
                forcing.force_at(model, k, dt_s).into()
            };
            let torque = self.attitude_id[i].map_or(0.0, |id| attitude[id]);
            for a in 0..3 {
                d.force[a][i] = f[a];
                d.dist_torque[a][i] = torque;
            }
        }
    }

    /// `control::Controller::update_with` of every lane: the law, the cascade, the attitude
    /// law and the law's state update.
    #[inline(always)]
    fn control(&mut self, t: &Targets, out: &mut Outcomes) {
        let c = &mut self.ctrl;
        let mut a = Z3;
        for ax in 0..3 {
            for i in 0..LANES {
                out.p_err[ax][i] = t.p[ax][i] - self.p[ax][i];
                out.v_err[ax][i] = t.v[ax][i] - self.v[ax][i];
            }
        }
        let (pe, ve) = (&out.p_err, &out.v_err);
        match self.law {
            LawKind::Hinf | LawKind::HinfI => {
                for ax in 0..3 {
                    for i in 0..LANES {
                        a[ax][i] = t.a[ax][i] + c.k_p[ax][i] * pe[ax][i] + c.k_v[ax][i] * ve[ax][i];
                    }
                }
            }
            LawKind::Ibs | LawKind::IbsUnprotected => {
                for ax in 0..3 {
                    for i in 0..LANES {
                        let (b, cc, kk, xi) =
                            (c.ibs_b[ax][i], c.ibs_c[ax][i], c.ibs_k[ax][i], c.integral[ax][i]);
                        let e2 = ve[ax][i] + b * pe[ax][i] + kk * xi;
                        a[ax][i] = t.a[ax][i] + (1.0 - b * b + kk) * pe[ax][i] + (b + cc) * e2 - b * kk * xi;
                    }
                }
            }
        }
        if self.law == LawKind::HinfI {
            observer_update(c, &self.v);
            for i in 0..LANES {
                let g = c.gravity[i];
                for ax in 0..3 {
                    a[ax][i] -= c.estimate[ax][i];
                }
                let floor = MIN_COMPENSATED_THRUST * g - g;
                c.floored[i] = a[2][i] < floor;
                a[2][i] = a[2][i].max(floor);
            }
        }
        for i in 0..LANES {
            a[2][i] += c.gravity[i];
        }
        out.specific_thrust = a;
        // The cascade with the measured attitude's trig. hinf-i's flies the estimated mass, the
        // others the nominal one.
        let mut mass = c.mass;
        if self.law == LawKind::HinfI {
            for i in 0..LANES {
                mass[i] = c.mass[i] / c.thrust_to_mass[i];
            }
        }
        let mut cos_tilt = Z;
        for i in 0..LANES {
            cos_tilt[i] = out.cos[0][i] * out.cos[1][i];
        }
        let mut sat = [Saturation::default(); LANES];
        if matches!(self.law, LawKind::Ibs) {
            // The protected IBS integrates by the saturation: the scalar function itself, per lane.
            for i in 0..LANES {
                let demand = Vector3::new(a[0][i], a[1][i], a[2][i]);
                let tt = thrust_and_tilt(
                    &demand,
                    mass[i],
                    c.gravity[i],
                    cos_tilt[i],
                    out.sin[2][i],
                    out.cos[2][i],
                );
                sat[i] = tt.saturation;
                out.thrust_cmd[i] = tt.thrust_n;
                out.zeta_d[0][i] = tt.phi_d_rad;
                out.zeta_d[1][i] = tt.theta_d_rad;
            }
        } else {
            let [thrust, phi_d, theta_d] =
                thrust_and_tilt_lanes(&a, &mass, &c.gravity, &cos_tilt, &out.sin[2], &out.cos[2]);
            out.thrust_cmd = thrust;
            out.zeta_d[0] = phi_d;
            out.zeta_d[1] = theta_d;
        }
        for i in 0..LANES {
            out.zeta_d[2][i] = t.psi[i];
            out.zeta_err[0][i] = out.zeta_d[0][i] - self.zeta[0][i];
            out.zeta_err[1][i] = out.zeta_d[1][i] - self.zeta[1][i];
            out.zeta_err[2][i] = wrap_angle(t.psi[i] - self.zeta[2][i]);
        }
        // The attitude law (control::cascade::attitude_torque) with the gyroscopic term.
        for i in 0..LANES {
            let e = [self.eta[0][i], self.eta[1][i], self.eta[2][i]];
            let k = c.rotor_inertia[i] * self.omega_r[i];
            let gyro = [k * e[1], -k * e[0], 0.0];
            for ax in 0..3 {
                out.torque_cmd[ax][i] =
                    c.k_zeta[ax][i] * out.zeta_err[ax][i] - c.k_eta[ax][i] * e[ax] + gyro[ax];
            }
        }
        if self.law == LawKind::HinfI {
            // `control::hinf_i::attitude_rate_feedforward`, as the scalar controller adds it.
            for i in 0..LANES {
                let zeta_d = Vector3::new(out.zeta_d[0][i], out.zeta_d[1][i], out.zeta_d[2][i]);
                if c.has_zeta_d_prev[i] {
                    let prev = Vector3::new(c.zeta_d_prev[0][i], c.zeta_d_prev[1][i], c.zeta_d_prev[2][i]);
                    let eta_d = attitude_rate_feedforward(&zeta_d, &prev, c.dt[i]);
                    for ax in 0..3 {
                        out.torque_cmd[ax][i] += c.k_eta[ax][i] * eta_d[ax];
                    }
                }
                c.has_zeta_d_prev[i] = zeta_d.iter().all(|x| x.is_finite());
                for ax in 0..3 {
                    c.zeta_d_prev[ax][i] = zeta_d[ax];
                }
            }
        }
        match self.law {
            LawKind::Hinf => {}
            LawKind::Ibs => {
                for i in 0..LANES {
                    let demand = Vector3::new(a[0][i], a[1][i], a[2][i]);
                    let err = Vector3::new(pe[0][i], pe[1][i], pe[2][i]);
                    for (ax, ok) in sat[i].integrable(&demand, &err).into_iter().enumerate() {
                        if ok {
                            c.integral[ax][i] += pe[ax][i] * c.dt[i];
                        }
                    }
                }
            }
            LawKind::IbsUnprotected => {
                for ax in 0..3 {
                    for i in 0..LANES {
                        c.integral[ax][i] += pe[ax][i] * c.dt[i];
                    }
                }
            }
            LawKind::HinfI => {
                let m = &c.nominal_mixer;
                for i in (0..LANES).filter(|&i| c.floored[i]) {
                    let asked =
                        Vector3::new(out.torque_cmd[0][i], out.torque_cmd[1][i], out.torque_cmd[2][i]);
                    let t = torque_within_rotors(out.thrust_cmd[i], &asked, m.kf[i], m.kd[i], m.lkf[i]);
                    for ax in 0..3 {
                        out.torque_cmd[ax][i] = t[ax];
                    }
                }
                let rotors = mix(&out.thrust_cmd, &out.torque_cmd, &c.nominal_mixer);
                for i in 0..LANES {
                    let (s, co) = ([out.sin[0][i], out.sin[1][i]], [out.cos[0][i], out.cos[1][i]]);
                    let (sp, cp) = (out.sin[2][i], out.cos[2][i]);
                    let dir = [cp * s[1] * co[0] + sp * s[0], sp * s[1] * co[0] - cp * s[0], co[1] * co[0]];
                    let f = rotors.thrust[i] / c.mass[i];
                    c.observed[i] = true;
                    for ax in 0..3 {
                        c.v_prev[ax][i] = self.v[ax][i];
                        c.applied[ax][i] = dir[ax] * f;
                    }
                }
            }
        }
    }

    /// RK4 with the actuation and disturbance held, then the ground (`plant::ground::contact`).
    /// The state at `t_k` is `out`'s (copied there by [`Slot::step`]); the new one goes to `self`.
    #[inline(always)]
    fn integrate(&mut self, act: &Applied, dt_s: f64, out: &mut Outcomes) {
        let pl = &self.plant;
        let x = &out.x;
        let (sin, cos) = (&out.sin, &out.cos);
        let mut xs = [ST0; 3];
        let mut acc = [(Z3, Z3); 3];
        let mut trig = [(Z3, Z3); 3];
        let dist = &Dist { force: &out.force, torque: &out.dist_torque };
        derivative(&x.eta, sin, cos, act, dist, pl, &mut out.dv, &mut out.deta);
        let (k1v, k1e) = (&out.dv, &out.deta);
        let [x2, x3, x4] = &mut xs;
        let [(s2, c2), (s3, c3), (s4, c4)] = &mut trig;
        let [(k2v, k2e), (k3v, k3e), (k4v, k4e)] = &mut acc;
        stage(x, sin, cos, [&x.v, k1v, &x.eta, k1e], 0.5 * dt_s, x2, s2, c2);
        derivative(&x2.eta, s2, c2, act, dist, pl, k2v, k2e);
        stage(x, sin, cos, [&x2.v, k2v, &x2.eta, k2e], 0.5 * dt_s, x3, s3, c3);
        derivative(&x3.eta, s3, c3, act, dist, pl, k3v, k3e);
        stage(x, sin, cos, [&x3.v, k3v, &x3.eta, k3e], dt_s, x4, s4, c4);
        derivative(&x4.eta, s4, c4, act, dist, pl, k4v, k4e);
        let w = dt_s / 6.0;
        for a in 0..3 {
            for i in 0..LANES {
                // k_j.p is stage j's v, k_j.zeta its eta (k1's: the state's).
                self.p[a][i] = x.p[a][i] + (x.v[a][i] + (x2.v[a][i] + x3.v[a][i]) * 2.0 + x4.v[a][i]) * w;
                self.v[a][i] = x.v[a][i] + (k1v[a][i] + (k2v[a][i] + k3v[a][i]) * 2.0 + k4v[a][i]) * w;
                self.zeta[a][i] =
                    x.zeta[a][i] + (x.eta[a][i] + (x2.eta[a][i] + x3.eta[a][i]) * 2.0 + x4.eta[a][i]) * w;
                self.eta[a][i] = x.eta[a][i] + (k1e[a][i] + (k2e[a][i] + k3e[a][i]) * 2.0 + k4e[a][i]) * w;
            }
        }
        for i in 0..LANES {
            // `contact` returns early on `z >= 0` only: a NaN height is put on the ground too.
            if self.p[2][i] < plant::GROUND_Z_M || self.p[2][i].is_nan() {
                self.p[2][i] = plant::GROUND_Z_M;
                if act.thrust[i] < pl.hover_thrust[i] {
                    for ax in 0..3 {
                        self.v[ax][i] = 0.0;
                        self.eta[ax][i] = 0.0;
                    }
                    self.zeta[0][i] = 0.0;
                    self.zeta[1][i] = 0.0;
                } else if self.v[2][i] < 0.0 {
                    self.v[2][i] = 0.0;
                }
            }
        }
    }
}

/// `control::cascade::thrust_and_tilt` of every lane, operation for operation, without the
/// saturation flags (only the protected IBS reads them): thrust, `phi_d`, `theta_d`. The
/// divisions and clips run in lane loops, the two `asin` per lane as the scalar calls them. A
/// lane whose roll demand passes the tilt limit (or is not a number), or whose thrust bounds are
/// out of order (the scalar `clamp` panics), is the scalar function's, which it calls.
#[inline(always)]
pub(super) fn thrust_and_tilt_lanes(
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
    let phi = s_phi.map(f64::asin);
    let mut sin_theta = Z;
    for i in 0..LANES {
        scalar[i] |= phi[i].abs() > MAX_TILT_RAD || phi[i].is_nan();
        let cos_phi_d = (1.0 - s_phi[i] * s_phi[i]).sqrt();
        sin_theta[i] = ((u_x[i] * cos_psi[i] + u_y[i] * sin_psi[i]) / cos_phi_d).clamp(-1.0, 1.0);
    }
    let mut theta = sin_theta.map(f64::asin);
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

/// What `plant::DisturbanceModel::force_at` recomputes at every step, kept: the pulses' step
/// ranges and the gusts' knot spacing (fixed for a `dt`), the two gust knots around the step
/// (fixed for a knot period; a pure function of seed, knot and axis). The same values, so the
/// same force, bit for bit.
#[derive(Debug, Clone, Default)]
pub(crate) struct Forcing {
    dt_bits: Option<u64>,
    /// `(on, off, axis, force_n)` of every pulse, in the model's order.
    pulses: Vec<(u64, u64, usize, f64)>,
    knot_steps: u64,
    /// The knot index `j` and the knots `j`, `j + 1` of every axis.
    knots: Option<(u64, [f64; 3], [f64; 3])>,
}

impl Forcing {
    fn new(model: &DisturbanceModel, dt_s: f64) -> Self {
        let pulses = model
            .pulses
            .iter()
            .map(|p| {
                let (on, off) = p.steps(dt_s);
                (on, off, p.axis.index(), p.force_n)
            })
            .collect();
        let knot_steps = model.gusts.as_ref().map_or(1, |g| g.knot_steps(dt_s));
        Self { dt_bits: Some(dt_s.to_bits()), pulses, knot_steps, knots: None }
    }

    /// `model.force_at(k, dt_s)`, operation for operation (`plant::Gusts::at_step` with the
    /// knots kept).
    fn force_at(&mut self, model: &DisturbanceModel, k: u64, dt_s: f64) -> Vector3<f64> {
        let t = k as f64 * dt_s;
        let mut force = model.wind.as_ref().map_or_else(Vector3::zeros, |w| w.at(t));
        if let Some(g) = &model.gusts {
            let knot_steps = self.knot_steps;
            let (j, r) = (k / knot_steps, k % knot_steps);
            let (_, a, b) = match self.knots {
                Some(held) if held.0 == j => held,
                _ => *self.knots.insert(knots(g, j)),
            };
            let u = r as f64 / knot_steps as f64;
            let s = u * u * (3.0 - 2.0 * u);
            force += Vector3::from_fn(|i, _| g.amplitude_n[i] * (a[i] + (b[i] - a[i]) * s));
        }
        for &(on, off, axis, force_n) in &self.pulses {
            if (on..off).contains(&k) {
                force[axis] += force_n;
            }
        }
        force
    }
}

/// Gust knots `j` and `j + 1` of every axis.
fn knots(g: &plant::Gusts, j: u64) -> (u64, [f64; 3], [f64; 3]) {
    (j, core::array::from_fn(|i| g.knot(j, i)), core::array::from_fn(|i| g.knot(j + 1, i)))
}

/// `control::hinf_i::DisturbanceObserver::update` of every lane, into `c.estimate`.
#[inline(always)]
fn observer_update(c: &mut Ctrl, v: &L3) {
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
