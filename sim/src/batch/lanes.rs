//! One vehicle slot of [`LANES`] worlds, struct of arrays: the plant (mixer, RK4, ground), the
//! controller (H-infinity, both IBS, hinf-i) and the disturbance sample, lane by lane.
//!
//! Every expression repeats the scalar one of `plant` and `control` operation for operation and
//! in the same order (no FMA: Rust never contracts `a * b + c`), so each lane computes the bits
//! `sim::fleet::Agent::step` computes. The attitude's `sin_cos` and the cascade's two `asin` are
//! `plant::trig`'s lane forms, branch-free and the scalar step's own functions, so they too are
//! lane loops the compiler vectorises, like everything else. Rare branches (a large RK4 attitude
//! shift, ground contact, a non-finite command, a cascade lane past the tilt limit) run per lane.
//!
//! # Layout
//! - `rk4`: the derivative and the RK4 stage with its series trig shift.
//! - `cascade`: `thrust_and_tilt` and hinf-i's disturbance observer of every lane.
//! - `forcing`: the disturbance force of every lane, with what does not change from step to step kept.

// Lane loops index several arrays with the same lane (and axis) index: iterators over zipped
// arrays would hide the struct-of-arrays shape the vectoriser needs to see.
#![allow(clippy::needless_range_loop)]

mod cascade;
mod forcing;
mod rk4;

use super::LANES;
use cascade::observer_update;
pub(super) use cascade::thrust_and_tilt_lanes;
use control::cascade::{thrust_and_tilt, Saturation};
use control::controller::MIN_COMPENSATED_THRUST;
use control::hinf_i::{attitude_rate_feedforward, torque_within_rotors};
use control::Law;
pub(crate) use forcing::ForceLanes;
use nalgebra::Vector3;
use plant::rotation::wrap_angle;
use plant::trig::sin_cos_lanes;
use plant::DisturbanceModel;
use rk4::{derivative, stage, Dist};

pub(crate) type L = [f64; LANES];
pub(crate) type L3 = [L; 3];

const Z: L = [0.0; LANES];
const Z3: L3 = [Z; 3];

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

/// The applied actuation of every lane, read where [`mix`] wrote it (`Outcomes`' fields).
#[derive(Clone, Copy)]
struct Applied<'a> {
    thrust: &'a L,
    torque: &'a L3,
    omega_r: &'a L,
}

/// Where [`mix`] writes: a temporary to return would be zeroed and copied on every step.
struct Mixed<'a> {
    thrust: &'a mut L,
    torque: &'a mut L3,
    omega_r: &'a mut L,
    rotor: &'a mut [L; 4],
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
fn mix(thrust_cmd: &L, torque_cmd: &L3, m: &MixerLanes, out: Mixed<'_>) {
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
    /// What `disturbance[i].force_at` derives from the models and `dt` (built at the first
    /// step, again if `dt` changes).
    pub forcing: ForceLanes,
    /// Which of the block's distinct attitude sinusoids lane `i` feels, if any.
    pub attitude_id: [Option<usize>; LANES],
}

impl Slot {
    /// One step at index `k` of every lane against `t`, written into `out`.
    #[inline(always)]
    pub fn step(&mut self, k: u64, dt_s: f64, attitude: &[f64], t: &Targets, out: &mut Outcomes) {
        self.sample(k, dt_s, attitude, out);
        for a in 0..3 {
            (out.sin[a], out.cos[a]) = sin_cos_lanes(&self.zeta[a]);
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
        let mixed = Mixed {
            thrust: &mut out.thrust,
            torque: &mut out.torque,
            omega_r: &mut out.omega_r,
            rotor: &mut out.rotor,
        };
        mix(&out.thrust_cmd, &out.torque_cmd, &self.plant.mixer, mixed);
        self.integrate(dt_s, out);
        self.omega_r = out.omega_r;
    }

    /// The disturbance of every lane: the force of every lane's model, the attitude torque
    /// from `attitude`, the block's values of its distinct sinusoids at this step
    /// (`attitude_id` says which is whose). Written into `out` where the derivatives read it
    /// (a copy would read the lanes' scalar stores back as vectors at once, which the store
    /// buffer cannot forward).
    #[inline(always)]
    fn sample(&mut self, k: u64, dt_s: f64, attitude: &[f64], out: &mut Outcomes) {
        self.forcing.force_at(&self.disturbance, k, dt_s, &mut out.force);
        for i in 0..LANES {
            let torque = self.attitude_id[i].map_or(0.0, |id| attitude[id]);
            for a in 0..3 {
                out.dist_torque[a][i] = torque;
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
                let (mut thrust, mut torque, mut omega_r, mut rotor) = (Z, Z3, Z, [Z; 4]);
                let rotors = Mixed {
                    thrust: &mut thrust,
                    torque: &mut torque,
                    omega_r: &mut omega_r,
                    rotor: &mut rotor,
                };
                mix(&out.thrust_cmd, &out.torque_cmd, &c.nominal_mixer, rotors);
                for i in 0..LANES {
                    let (s, co) = ([out.sin[0][i], out.sin[1][i]], [out.cos[0][i], out.cos[1][i]]);
                    let (sp, cp) = (out.sin[2][i], out.cos[2][i]);
                    let dir = [cp * s[1] * co[0] + sp * s[0], sp * s[1] * co[0] - cp * s[0], co[1] * co[0]];
                    let f = thrust[i] / c.mass[i];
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
    fn integrate(&mut self, dt_s: f64, out: &mut Outcomes) {
        let pl = &self.plant;
        let act = &Applied { thrust: &out.thrust, torque: &out.torque, omega_r: &out.omega_r };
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
