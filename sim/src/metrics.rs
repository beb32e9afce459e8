//! Streaming metrics of MODEL.md section 8, updated on every step whatever the log rate.
//!
//! Per vehicle, the tracked error is `|p_Ld - p_L|` for the leader and `|p_Fd - p_F|` for a
//! follower, where `p_Fd` comes from the leader's *true* state at the same step (so delay and
//! sample-and-hold show up as error). Definitions:
//! - `rmse_m`, `rmse_after_m`: RMS over the run / after the transient;
//! - `peak_after_m`: the largest error after the transient;
//! - `overshoot_m`: the largest error in the transient after the error first fell below 10 %
//!   of its initial value (None if it never did);
//! - `distance_rmse_m`: RMS of `||p_L - p_F| - d|` (followers);
//! - `yaw_rmse_rad`: RMS of `psi_Ld - psi_L` (leader) or `psi_L - psi_F` (followers), wrapped;
//! - effort: RMS of `f - m^ g` and of `|tau|`;
//! - `l2_gain`: `sqrt(sum |z - z_twin|^2 / sum |d|^2)` with `z = [sqrt(W1) p~, sqrt(W2) zeta~,
//!   sqrt(W3) v~, sqrt(W4) eta~, u_t, u_r]`, `d = [d_v/m^, d_eta]`, against the undisturbed twin;
//! - per force pulse: the peak tracked error until the next pulse, and the recovery time from
//!   the pulse onset until the *pulse response* is back under [`RECOVERY_BAND_M`] for
//!   [`RECOVERY_HOLD_S`]. The pulse response is the distance between the vehicle and its
//!   pulse-free twin (same run, same attitude disturbance and wind, no pulses), so recovery
//!   is not confused with the steady wobble that the other disturbances cause.

use crate::fleet::{Role, StepOutcome};
use crate::runner::{Frame, Observer};
use control::{follower_target, HinfDesign, LeaderSample};
use nalgebra::{SVector, Vector3};
use plant::rotation::wrap_angle;
use plant::E3;
use serde::Serialize;

pub const TRANSIENT_S: f64 = 10.0;
pub const RECOVERY_BAND_M: f64 = 0.01;
pub const RECOVERY_HOLD_S: f64 = 1.0;

#[derive(Debug, Clone, Copy, Default)]
struct Rms {
    sum_sq: f64,
    n: u64,
}

impl Rms {
    fn add(&mut self, x: f64) {
        self.sum_sq += x * x;
        self.n += 1;
    }
    /// None when nothing was sampled (e.g. after the transient of a run shorter than it): an
    /// empty RMS is `null` in the JSON, as in the coordinator's metrics, never 0.
    fn value(&self) -> Option<f64> {
        (self.n > 0).then(|| (self.sum_sq / self.n as f64).sqrt())
    }
}

/// Error statistics of one signal.
#[derive(Debug, Clone, Copy, Default)]
struct ErrorStats {
    all: Rms,
    after: Rms,
    peak_after: f64,
    initial: Option<f64>,
    settled: bool,
    overshoot: Option<f64>,
}

impl ErrorStats {
    fn add(&mut self, t_s: f64, e: f64) {
        self.all.add(e);
        let e0 = *self.initial.get_or_insert(e);
        if t_s >= TRANSIENT_S {
            self.after.add(e);
            self.peak_after = self.peak_after.max(e);
        } else {
            if !self.settled && e <= 0.1 * e0 {
                self.settled = true;
            }
            if self.settled {
                self.overshoot = Some(self.overshoot.map_or(e, |o: f64| o.max(e)));
            }
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize)]
pub struct PulseMetrics {
    pub start_s: f64,
    /// Largest tracked error from the onset to the next pulse.
    pub peak_m: f64,
    /// Largest distance to the pulse-free twin from the onset until the recovery (or, when
    /// it never recovers, the next pulse or the end).
    pub response_peak_m: f64,
    /// From the pulse onset; None if the error never settled before the next pulse or the end.
    pub recovery_s: Option<f64>,
}

#[derive(Debug, Clone, Copy)]
struct PulseTracker {
    start_s: f64,
    end_s: f64,
    window_end_s: f64,
    peak: f64,
    response_peak: f64,
    below_since: Option<f64>,
    recovered_at: Option<f64>,
}

impl PulseTracker {
    /// `e` is the tracked error (for the peak), `response` the pulse response.
    fn add(&mut self, t: f64, e: f64, response: f64) {
        if t < self.start_s || t >= self.window_end_s {
            return;
        }
        self.peak = self.peak.max(e);
        // The response matters until the recovery: after it, no twin needs to fly for it.
        if self.recovered_at.is_some() {
            return;
        }
        self.response_peak = self.response_peak.max(response);
        let e = response;
        if t < self.end_s {
            return;
        }
        if e <= RECOVERY_BAND_M {
            let since = *self.below_since.get_or_insert(t);
            if t - since >= RECOVERY_HOLD_S {
                self.recovered_at = Some(since);
            }
        } else {
            self.below_since = None;
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct VehicleMetrics {
    pub role: &'static str,
    pub rmse_m: Option<f64>,
    pub rmse_after_m: Option<f64>,
    pub peak_after_m: Option<f64>,
    pub overshoot_m: Option<f64>,
    pub distance_rmse_m: Option<f64>,
    pub distance_rmse_after_m: Option<f64>,
    pub distance_peak_after_m: Option<f64>,
    pub yaw_rmse_rad: Option<f64>,
    pub yaw_rmse_after_rad: Option<f64>,
    pub thrust_rms_n: Option<f64>,
    pub torque_rms_nm: Option<f64>,
    pub l2_gain: Option<f64>,
    pub pulses: Vec<PulseMetrics>,
}

/// The metrics of one run; `leader_rmse_m` and `formation_rmse_m` (worst follower) repeat the
/// headline numbers of the per-vehicle entries.
#[derive(Debug, Clone, Serialize)]
pub struct RunMetrics {
    pub leader_rmse_m: Option<f64>,
    pub leader_rmse_after_m: Option<f64>,
    pub formation_rmse_m: Option<f64>,
    pub formation_rmse_after_m: Option<f64>,
    pub distance_rmse_m: Option<f64>,
    pub distance_rmse_after_m: Option<f64>,
    pub vehicles: Vec<VehicleMetrics>,
    pub steps: u64,
    pub finite: bool,
}

struct Track {
    role: Role,
    err: ErrorStats,
    dist: ErrorStats,
    yaw_all: Rms,
    yaw_after: Rms,
    thrust: Rms,
    torque: Rms,
    l2_num: f64,
    l2_den: f64,
    pulses: Vec<PulseTracker>,
}

pub struct MetricsObserver {
    tracks: Vec<Track>,
    model: Model,
    steps: u64,
    finite: bool,
}

/// What the performance output needs of the controllers' nominal model and the weights.
#[derive(Debug, Clone, Copy)]
struct Model {
    sqrt_w: [Vector3<f64>; 4],
    mass_kg: f64,
    gravity_mps2: f64,
    rotor_inertia_kg_m2: f64,
}

impl MetricsObserver {
    /// `roles[0]` is the leader; `params` the controllers' nominal model (mass, gravity and
    /// rotor inertia of the performance output); `pulses` the force pulses of the run.
    pub fn new(
        roles: &[Role],
        design: &HinfDesign,
        params: &plant::VehicleParams,
        pulses: &[plant::ForcePulse],
        end_s: f64,
    ) -> Self {
        let mut windows: Vec<(f64, f64)> = pulses.iter().map(|p| (p.start_s, p.duration_s)).collect();
        windows.sort_by(|a, b| a.0.total_cmp(&b.0));
        let pulses: Vec<PulseTracker> = windows
            .iter()
            .enumerate()
            .map(|(i, &(s, length_s))| PulseTracker {
                start_s: s,
                end_s: s + length_s,
                window_end_s: windows.get(i + 1).map_or(end_s, |w| w.0),
                peak: 0.0,
                response_peak: 0.0,
                below_since: None,
                recovered_at: None,
            })
            .collect();
        let tracks = roles
            .iter()
            .map(|&role| Track {
                role,
                err: ErrorStats::default(),
                dist: ErrorStats::default(),
                yaw_all: Rms::default(),
                yaw_after: Rms::default(),
                thrust: Rms::default(),
                torque: Rms::default(),
                l2_num: 0.0,
                l2_den: 0.0,
                pulses: pulses.clone(),
            })
            .collect();
        let sqrt_w = [
            design.w1.map(f64::sqrt),
            design.w2.map(f64::sqrt),
            design.w3.map(f64::sqrt),
            design.w4.map(f64::sqrt),
        ];
        let model = Model {
            sqrt_w,
            mass_kg: params.mass_kg,
            gravity_mps2: params.gravity_mps2,
            rotor_inertia_kg_m2: params.rotor_inertia_kg_m2,
        };
        Self { tracks, model, steps: 0, finite: true }
    }
}

/// What the performance output `z` of one vehicle at one step is made of.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PerformanceInputs {
    /// `R(zeta) e`, the thrust direction of the state at `t_k`.
    pub dir: Vector3<f64>,
    pub eta: Vector3<f64>,
    pub target_a: Vector3<f64>,
    /// The applied thrust, rotor residual and torque.
    pub thrust_n: f64,
    pub omega_r_rad_s: f64,
    pub torque_nm: Vector3<f64>,
    pub p_err: Vector3<f64>,
    pub zeta_err: Vector3<f64>,
    pub v_err: Vector3<f64>,
}

impl PerformanceInputs {
    fn of(o: &StepOutcome) -> Self {
        let x = &o.state;
        Self {
            dir: plant::rotation::rotation(&x.zeta).column(2).into_owned(),
            eta: x.eta,
            target_a: o.target.a,
            thrust_n: o.record.applied.thrust_n,
            omega_r_rad_s: o.record.applied.omega_r_rad_s,
            torque_nm: o.record.applied.torque_nm,
            p_err: o.output.p_err,
            zeta_err: o.output.zeta_err,
            v_err: o.output.v_err,
        }
    }
}

/// The performance output `z` of one vehicle at one step.
fn performance_output(m: &Model, o: &PerformanceInputs) -> SVector<f64, 18> {
    let [w1, w2, w3, w4] = &m.sqrt_w;
    let u_t = o.target_a + E3 * m.gravity_mps2 - o.dir * (o.thrust_n / m.mass_kg);
    let g = plant::gyroscopic_torque(&o.eta, o.omega_r_rad_s, m.rotor_inertia_kg_m2);
    let u_r = g - o.torque_nm;
    let parts = [
        w1.component_mul(&o.p_err),
        w2.component_mul(&o.zeta_err),
        w3.component_mul(&o.v_err),
        w4.component_mul(&(-o.eta)),
        u_t,
        u_r,
    ];
    SVector::<f64, 18>::from_iterator(parts.iter().flat_map(|p| p.iter().copied()))
}

impl MetricsObserver {
    pub fn finish(self) -> RunMetrics {
        let vehicles: Vec<VehicleMetrics> = self
            .tracks
            .iter()
            .map(|t| {
                let follower = matches!(t.role, Role::Follower(_));
                VehicleMetrics {
                    role: if follower { "follower" } else { "leader" },
                    rmse_m: t.err.all.value(),
                    rmse_after_m: t.err.after.value(),
                    peak_after_m: (t.err.after.n > 0).then_some(t.err.peak_after),
                    overshoot_m: t.err.overshoot,
                    distance_rmse_m: follower.then(|| t.dist.all.value()).flatten(),
                    distance_rmse_after_m: follower.then(|| t.dist.after.value()).flatten(),
                    distance_peak_after_m: (follower && t.dist.after.n > 0).then_some(t.dist.peak_after),
                    yaw_rmse_rad: t.yaw_all.value(),
                    yaw_rmse_after_rad: t.yaw_after.value(),
                    thrust_rms_n: t.thrust.value(),
                    torque_rms_nm: t.torque.value(),
                    l2_gain: (t.l2_den > 0.0).then(|| (t.l2_num / t.l2_den).sqrt()),
                    pulses: t
                        .pulses
                        .iter()
                        .map(|p| PulseMetrics {
                            start_s: p.start_s,
                            peak_m: p.peak,
                            response_peak_m: p.response_peak,
                            recovery_s: p.recovered_at.map(|r| r - p.start_s),
                        })
                        .collect(),
                }
            })
            .collect();
        // The worst vehicle's value; None when no vehicle has one.
        let worst = |f: fn(&VehicleMetrics) -> Option<f64>| vehicles.iter().filter_map(f).reduce(f64::max);
        RunMetrics {
            leader_rmse_m: vehicles.first().and_then(|v| v.rmse_m),
            leader_rmse_after_m: vehicles.first().and_then(|v| v.rmse_after_m),
            formation_rmse_m: worst(|v| if v.role == "follower" { v.rmse_m } else { None }),
            formation_rmse_after_m: worst(|v| if v.role == "follower" { v.rmse_after_m } else { None }),
            distance_rmse_m: worst(|v| v.distance_rmse_m),
            distance_rmse_after_m: worst(|v| v.distance_rmse_after_m),
            vehicles,
            steps: self.steps,
            finite: self.finite,
        }
    }
}

/// One tracked error's sums over a run, as [`ErrorStats`] keeps them.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ErrorSums {
    pub all_sq: f64,
    pub after_sq: f64,
    pub peak_after: f64,
    /// The first error (read only when some step was summed).
    pub initial: f64,
    /// The largest error of the transient after it first fell under 10 % of the initial one.
    pub overshoot: Option<f64>,
}

/// One vehicle's sums over a run but its pulses and L2 terms ([`MetricsObserver::absorb`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct TrackSums {
    pub err: ErrorSums,
    /// A follower's `||p_L - p_F| - d|`.
    pub dist: Option<ErrorSums>,
    pub yaw_all_sq: f64,
    pub yaw_after_sq: f64,
    /// Of `f - m^ g` ([`MetricsObserver::hover_n`]).
    pub thrust_sq: f64,
    pub torque_sq: f64,
    pub finite: bool,
}

/// What one step adds to one vehicle's metrics ([`MetricsObserver::add`]), computed by the
/// caller: [`MetricsObserver::observe`] from a frame, the batched core from its lanes.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Signals {
    pub finite: bool,
    /// The tracked error `|p_d - p|`.
    pub err_m: f64,
    /// A follower's `||p_L - p_F| - d|`.
    pub distance_m: Option<f64>,
    /// The wrapped yaw error.
    pub yaw_err_rad: f64,
    /// The applied thrust and the norm of the applied torque.
    pub thrust_n: f64,
    pub torque_nm: f64,
    /// The distance to the pulse-free twin, when it flies.
    pub response_m: Option<f64>,
    /// `|z - z_twin|^2` and `|d|^2`, when the undisturbed twin flies.
    pub l2: Option<(f64, f64)>,
}

impl MetricsObserver {
    /// Folds one vehicle's signals of the step at `t_s` into its statistics.
    pub(crate) fn add(&mut self, vehicle: usize, t_s: f64, s: &Signals) {
        let hover = self.hover_n();
        let track = &mut self.tracks[vehicle];
        self.finite &= s.finite;
        if let Some(d) = s.distance_m {
            track.dist.add(t_s, d);
        }
        track.err.add(t_s, s.err_m);
        track.yaw_all.add(s.yaw_err_rad);
        if t_s >= TRANSIENT_S {
            track.yaw_after.add(s.yaw_err_rad);
        }
        track.thrust.add(s.thrust_n - hover);
        track.torque.add(s.torque_nm);
        if let Some(response) = s.response_m {
            self.add_response(vehicle, t_s, s.err_m, response);
        }
        if let Some(l2) = s.l2 {
            self.add_l2(vehicle, l2);
        }
    }

    /// Folds one vehicle's tracked error and pulse response at `t_s` into its pulses.
    pub(crate) fn add_response(&mut self, vehicle: usize, t_s: f64, err_m: f64, response_m: f64) {
        for p in &mut self.tracks[vehicle].pulses {
            p.add(t_s, err_m, response_m);
        }
    }

    /// Adds one vehicle's `(|z - z_twin|^2, |d|^2)` of one step ([`MetricsObserver::l2_terms`]).
    pub(crate) fn add_l2(&mut self, vehicle: usize, (num, den): (f64, f64)) {
        let track = &mut self.tracks[vehicle];
        track.l2_num += num;
        track.l2_den += den;
    }

    /// The thrust the effort is measured from: the nominal model's hover thrust.
    pub(crate) fn hover_n(&self) -> f64 {
        self.model.mass_kg * self.model.gravity_mps2
    }

    /// Takes over what [`MetricsObserver::add`] would have summed for `vehicle` over a whole
    /// run of `steps` steps, `steps_after` of them after the transient, summed elsewhere (the
    /// batched core, lane by lane) with the same operations in the same order; the pulses
    /// and the L2 sums still come step by step.
    pub(crate) fn absorb(&mut self, vehicle: usize, steps: u64, steps_after: u64, sums: &TrackSums) {
        let rms = |sum_sq: f64, n: u64| Rms { sum_sq, n };
        let errors = |e: &ErrorSums| ErrorStats {
            all: rms(e.all_sq, steps),
            after: rms(e.after_sq, steps_after),
            peak_after: e.peak_after,
            initial: (steps > 0).then_some(e.initial),
            settled: e.overshoot.is_some(),
            overshoot: e.overshoot,
        };
        let track = &mut self.tracks[vehicle];
        track.err = errors(&sums.err);
        if let Some(d) = &sums.dist {
            track.dist = errors(d);
        }
        track.yaw_all = rms(sums.yaw_all_sq, steps);
        track.yaw_after = rms(sums.yaw_after_sq, steps_after);
        track.thrust = rms(sums.thrust_sq, steps);
        track.torque = rms(sums.torque_sq, steps);
        self.finite &= sums.finite;
        self.steps = steps;
    }

    /// Whether any pulse response is still read at `t_s` or later: some pulse has neither
    /// recovered nor reached the end of its window. Once not, the pulse-free twin may stop.
    pub(crate) fn needs_response(&self, t_s: f64) -> bool {
        self.tracks.iter().flat_map(|t| &t.pulses).any(|p| p.recovered_at.is_none() && t_s < p.window_end_s)
    }

    /// Counts a step whose vehicles have all been added.
    pub(crate) fn step_done(&mut self) {
        self.steps += 1;
    }

    /// `(|z - z_twin|^2, |d|^2)` of one vehicle at one step: what the empirical L2 gain sums.
    pub(crate) fn l2_terms(
        &self,
        main: &PerformanceInputs,
        twin: &PerformanceInputs,
        dist: &plant::Disturbance,
    ) -> (f64, f64) {
        let z = performance_output(&self.model, main);
        let zn = performance_output(&self.model, twin);
        (
            (z - zn).norm_squared(),
            (dist.force_n / self.model.mass_kg).norm_squared() + dist.torque_nm.norm_squared(),
        )
    }
}

impl Observer for MetricsObserver {
    fn observe(&mut self, frame: &Frame<'_>) {
        let t = frame.t_s;
        let lead = &frame.outcomes[0];
        let leader_now: LeaderSample = lead.leader_sample();
        for (i, o) in frame.outcomes.iter().enumerate() {
            let x = &o.state;
            let (err, yaw_err, distance) = match self.tracks[i].role {
                Role::Leader => ((o.target.p - x.p).norm(), wrap_angle(o.target.psi_rad - x.zeta[2]), None),
                Role::Follower(g) => {
                    let want = follower_target(&g, &leader_now);
                    let d = ((leader_now.p - x.p).norm() - g.d_m).abs();
                    ((want.p - x.p).norm(), wrap_angle(leader_now.psi_rad - x.zeta[2]), Some(d))
                }
            };
            let l2 = frame.twin.map(|twin| {
                let (z, zn) = (PerformanceInputs::of(o), PerformanceInputs::of(&twin[i]));
                self.l2_terms(&z, &zn, &o.disturbance)
            });
            let signals = Signals {
                finite: x.is_finite(),
                err_m: err,
                distance_m: distance,
                yaw_err_rad: yaw_err,
                thrust_n: o.record.applied.thrust_n,
                torque_nm: o.record.applied.torque_nm.norm(),
                response_m: frame.pulse_free.map(|pf| (x.p - pf[i].state.p).norm()),
                l2,
            };
            self.add(i, t, &signals);
        }
        self.step_done();
    }
}
