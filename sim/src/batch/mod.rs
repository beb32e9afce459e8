//! The batched core: many worlds stepped at once, struct of arrays, each world bit for bit the
//! run `sim::runner::evaluate` flies (the same states, the same metrics).
//!
//! # Layout
//! - [`run`]: the entry point. Worlds of the same shape (vehicles and their laws, steps, `dt`,
//!   which twins fly) are grouped, cut into blocks of [`LANES`] worlds, and the blocks are
//!   spread over threads; memory is one block per thread, whatever the number of worlds.
//! - [`Block`]: one block: for each fleet (the disturbed run and its twins, as the runner flies
//!   them) and each vehicle slot a [`lanes`] struct of arrays, the leader links and the
//!   streaming metrics of every world.
//! - `twins`: which fleets fly ([`plan`], the shapes) and the pulse-free twin's fork from the
//!   disturbed fleet at the block's first pulse onset.
//! - `lanes`: the plant, the controller and the disturbance of one slot, lane by lane.
//! - `attitude`: the block's attitude sinusoids, one sine per distinct frequency per step.
//! - `slot`: a vehicle slot's lanes built from the agents of its worlds.
//! - `ring`: the leader's last samples, which delayed and periodic links read lane by lane.
//! - `stats`: the streaming metrics of every world, summed lane by lane.
//! - [`Isa`]: the block step compiled for AVX2 and AVX-512 too, picked at run time.
//!
//! A world the batch cannot represent (a vehicle or controller that does not start fresh, as
//! [`RunSpec::agents`] builds them) is flown by the scalar runner instead: the result is the
//! same either way.

// Lane loops index several arrays with the same lane index (see `lanes`).
#![allow(clippy::needless_range_loop)]

mod attitude;
mod isa;
mod lanes;
mod ring;
mod slot;
mod stats;
#[cfg(test)]
mod tests;
mod twins;

pub use isa::Isa;
pub use twins::plan;

use crate::fleet::{Agent, LeaderLink, Role, StepOutcome};
use crate::metrics::{MetricsObserver, PerformanceInputs, RunMetrics};
use crate::mission::RunSpec;
use crate::reference::Reference;
use crate::runner::{Frame, Observer};
use attitude::AttitudeSines;
use control::controller::hinf_i_leader_sample;
use control::formation::follower_target_from;
use control::{ControlOutput, Geometry, LeaderSample, Target};
use lanes::{LawKind, Outcomes, Slot, Targets, L3};
use nalgebra::Vector3;
use plant::rotation::thrust_direction;
use plant::{Actuation, Command, Disturbance, State, StateDot, StepRecord};
use ring::{LeadLanes, LeaderRing};
use slot::slot;
use std::sync::atomic::{AtomicUsize, Ordering};
use twins::{fleets, fresh, shape};

/// Worlds stepped together in one block: 8 doubles fill an AVX-512 register, or four SSE2
/// ones, which keeps the lane loops free of remainders.
pub const LANES: usize = 8;

/// Steps between two looks at whether the pulse-free twin is still needed.
const RETIRE_EVERY: u64 = 64;

/// Flies every spec and returns its metrics, in the order of `specs`, on `threads` threads.
/// Each result equals `sim::runner::evaluate(spec, &mut [])`.
pub fn run(specs: &[RunSpec], threads: usize) -> Vec<RunMetrics> {
    run_with(specs, threads, Isa::best())
}

/// [`run`] with the block step of `isa` (the baseline's where this CPU lacks it): the same
/// results, for measuring and testing each variant.
pub fn run_with(specs: &[RunSpec], threads: usize, isa: Isa) -> Vec<RunMetrics> {
    let blocks = plan(specs);
    let next = AtomicUsize::new(0);
    let mut results: Vec<Option<RunMetrics>> = (0..specs.len()).map(|_| None).collect();
    let parts: Vec<Vec<(usize, RunMetrics)>> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads.max(1))
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let b = next.fetch_add(1, Ordering::Relaxed);
                        let Some(members) = blocks.get(b) else { break };
                        done.extend(run_members(specs, members, isa));
                    }
                    done
                })
            })
            .collect();
        // A worker that panicked leaves its worlds to the scalar runner below.
        workers.into_iter().filter_map(|w| w.join().ok()).collect()
    });
    for (i, m) in parts.into_iter().flatten() {
        results[i] = Some(m);
    }
    results
        .into_iter()
        .zip(specs)
        .map(|(m, spec)| m.unwrap_or_else(|| crate::runner::evaluate(spec, &mut [])))
        .collect()
}

fn run_members(specs: &[RunSpec], members: &[usize], isa: Isa) -> Vec<(usize, RunMetrics)> {
    let worlds: Vec<&RunSpec> = members.iter().map(|&i| &specs[i]).collect();
    match Block::new(&worlds) {
        Some(mut block) => {
            block.isa = isa;
            block.run();
            members.iter().copied().zip(block.finish()).collect()
        }
        None => members.iter().map(|&i| (i, crate::runner::evaluate(&specs[i], &mut []))).collect(),
    }
}

/// One fleet of a block: a slot per vehicle, and per follower slot the leader links and the
/// geometry of every lane.
pub(crate) struct Fleet {
    slots: Vec<Slot>,
    links: Vec<Vec<LeaderLink>>,
    /// Lanes whose link is ideal (no delay, every step, no faults): the follower holds this
    /// step's sample, as the link would hand it over, so the link is not flown.
    direct: [bool; LANES],
    geometry: Vec<[Option<Geometry>; LANES]>,
    /// `geometry.delta()` of every follower slot and lane, computed once.
    delta: Vec<[Vector3<f64>; LANES]>,
    /// Follower slots whose every lane has a geometry and an ideal link.
    ideal: Vec<bool>,
    /// The leader's last samples, when every lane's link is short enough to read from them
    /// (else the links fly).
    ring: Option<LeaderRing>,
    /// Whether some follower slot reads the ring, and what it read this step.
    ringed: bool,
    held: LeadLanes,
    held_some: [bool; LANES],
    /// `sin_cos` of the leader's heading at the current step, per lane.
    lead_psi: [(f64, f64); LANES],
    holds: Vec<[Target; LANES]>,
    targets: Vec<Targets>,
    outcomes: Vec<Outcomes>,
}

/// [`LANES`] worlds of one shape, stepped together. Lanes beyond the worlds given repeat the
/// last world and are discarded.
pub struct Block {
    worlds: usize,
    steps: u64,
    dt_s: f64,
    references: Vec<Reference>,
    /// The first lane whose reference equals lane `i`'s: its sample is lane `i`'s.
    same_reference: [usize; LANES],
    /// The leader's target of every lane at the current step, overwritten every step (a
    /// field rather than a local, which would be zeroed first).
    lead: Targets,
    fleets: Vec<Fleet>,
    metrics: Vec<MetricsObserver>,
    /// The metrics' sums of every lane, handed to `metrics` at the end.
    stats: stats::BlockStats,
    /// The distinct attitude sinusoids of the block's vehicles, and their values this step.
    attitude: AttitudeSines,
    /// Indices into `fleets` of the undisturbed and the pulse-free twin.
    twin: Option<usize>,
    pulse_free: Option<usize>,
    /// The first step of any pulse of any world of the block ([`RunSpec::pulse_fork_step`]):
    /// the pulse-free twin is forked from the disturbed fleet then, and flies from then on.
    /// Before it, the disturbed fleet stands for it (the same bits).
    fork_step: u64,
    /// Whether the pulse-free twin has been forked and flies.
    forked: bool,
    /// Whether the pulse-free twin has stopped: no world reads a pulse response any more
    /// (`MetricsObserver::needs_response`), so its outcomes stay those of its last step.
    retired: bool,
    /// Fly the pulse-free twin to the end anyway (observers are handed its frames).
    keep_twins: bool,
    /// What [`Block::step`] runs with: the widest this CPU has unless set otherwise.
    isa: Isa,
}

pub(super) fn lane_fn<T: Copy + Default>(f: impl Fn(usize) -> T) -> [T; LANES] {
    core::array::from_fn(f)
}

impl Fleet {
    fn new(worlds: &[Vec<Agent>], spec: &[&RunSpec]) -> Self {
        let vehicles = worlds[0].len();
        let at = |i: usize| i.min(worlds.len() - 1);
        let slots = (0..vehicles).map(|v| slot(&worlds.iter().map(|w| &w[v]).collect::<Vec<_>>())).collect();
        let links = (1..vehicles)
            .map(|_| {
                (0..LANES)
                    .map(|i| LeaderLink::new(spec[at(i)].delay_steps, spec[at(i)].exchange_every_steps))
                    .collect()
            })
            .collect();
        let ring = LeaderRing::new(
            core::array::from_fn(|i| spec[at(i)].delay_steps),
            core::array::from_fn(|i| spec[at(i)].exchange_every_steps),
        );
        let direct = core::array::from_fn(|i| {
            let s = spec[at(i)];
            s.delay_steps == 0 && s.exchange_every_steps <= 1 && s.link_faults.is_none()
        });
        let geometry: Vec<[Option<Geometry>; LANES]> = (0..vehicles)
            .map(|v| {
                core::array::from_fn(|i| match worlds[at(i)][v].role {
                    Role::Follower(g) => Some(g),
                    Role::Leader => None,
                })
            })
            .collect();
        let ideal: Vec<bool> =
            geometry.iter().map(|g| g.iter().all(Option::is_some) && direct.iter().all(|&d| d)).collect();
        let delta = geometry
            .iter()
            .map(|g| core::array::from_fn(|i| g[i].map_or_else(Vector3::zeros, |g| g.delta())))
            .collect();
        let holds = (0..vehicles)
            .map(|v| {
                core::array::from_fn(|i| {
                    let s = worlds[at(i)][v].vehicle.state;
                    Target::hold(s.p, s.zeta[2])
                })
            })
            .collect();
        Self {
            slots,
            links,
            direct,
            ringed: ring.is_some() && vehicles > 1 && !ideal.iter().skip(1).all(|&x| x),
            ideal,
            ring,
            held: LeadLanes::default(),
            held_some: [false; LANES],
            geometry,
            delta,
            lead_psi: [(0.0, 1.0); LANES],
            holds,
            targets: vec![Targets::default(); vehicles],
            outcomes: vec![Outcomes::default(); vehicles],
        }
    }

    /// One step of every vehicle, leader first, as `sim::runner`'s fleet steps.
    #[inline(always)]
    fn step(&mut self, k: u64, dt_s: f64, attitude: &[f64], lead: &Targets) {
        self.targets[0] = *lead;
        let (first, rest) = self.outcomes.split_at_mut(1);
        self.slots[0].step(k, dt_s, attitude, lead, &mut first[0]);
        let o = &first[0];
        // The leader's heading is its `zeta[2]` at `t_k`, whose trig its step just computed.
        self.lead_psi = core::array::from_fn(|i| (o.sin[2][i], o.cos[2][i]));
        if let Some(ring) = self.ring.as_mut().filter(|_| self.ringed) {
            ring.push(k, o);
            ring.held(k, &mut self.held, &mut self.held_some);
        }
        for (f, out) in rest.iter_mut().enumerate() {
            let s = f + 1;
            let t = &mut self.targets[s];
            let hinf_i = self.slots[s].law == LawKind::HinfI;
            if self.ideal[s] {
                // Every lane follows this step's sample: a lane loop the compiler vectorises.
                for i in 0..LANES {
                    let sample = leader_sample(o, i);
                    let l = if hinf_i { hinf_i_leader_sample(&sample) } else { sample };
                    set_target(t, i, &follower_target_from(&self.delta[s][i], self.lead_psi[i], &l));
                }
                self.slots[s].step(k, dt_s, attitude, t, out);
                continue;
            }
            if self.ringed {
                let (lead, some) = (&self.held, &self.held_some);
                // The same for every lane: a lane loop too, then the lanes without a sample
                // (or a geometry) keep their hold.
                for i in 0..LANES {
                    let sample = held_sample(lead, i);
                    let l = if hinf_i { hinf_i_leader_sample(&sample) } else { sample };
                    let trig = (lead.sin_psi[i], lead.cos_psi[i]);
                    let target = follower_target_from(&self.delta[s][i], trig, &l);
                    let keep = some[i] && self.geometry[s][i].is_some();
                    set_target(t, i, if keep { &target } else { &self.holds[s][i] });
                }
                self.slots[s].step(k, dt_s, attitude, t, out);
                continue;
            }
            for i in 0..LANES {
                let sample = &leader_sample(o, i);
                let held = if self.direct[i] {
                    Some(sample)
                } else {
                    let link = &mut self.links[f][i];
                    link.publish(k, *sample);
                    link.at(k)
                };
                let target = match (&self.geometry[s][i], held) {
                    (Some(_), Some(l)) => {
                        // `control::Law::leader_sample`: hinf-i bounds the yaw acceleration.
                        let l = &if hinf_i { hinf_i_leader_sample(l) } else { *l };
                        // The held sample is mostly this step's: its heading's trig is known.
                        let trig = if l.psi_rad.to_bits() == sample.psi_rad.to_bits() {
                            self.lead_psi[i]
                        } else {
                            plant::trig::sin_cos(l.psi_rad)
                        };
                        follower_target_from(&self.delta[s][i], trig, l)
                    }
                    _ => self.holds[s][i],
                };
                set_target(t, i, &target);
            }
            self.slots[s].step(k, dt_s, attitude, t, out);
        }
    }

    /// What `sim::metrics` computes `z` from, for vehicle `v` in lane `i`.
    fn performance(&self, v: usize, i: usize) -> PerformanceInputs {
        let (o, t) = (&self.outcomes[v], &self.targets[v]);
        let g = |x: &[[f64; LANES]; 3]| Vector3::new(x[0][i], x[1][i], x[2][i]);
        let (s, c) = (g(&o.sin), g(&o.cos));
        PerformanceInputs {
            // R(zeta) e from the step's own trig: `rotation` computes the same sines and cosines.
            dir: thrust_direction(s[0], c[0], s[1], c[1], s[2], c[2]),
            eta: g(&o.x.eta),
            target_a: g(&t.a),
            thrust_n: o.thrust[i],
            omega_r_rad_s: o.omega_r[i],
            torque_nm: g(&o.torque),
            p_err: g(&o.p_err),
            zeta_err: g(&o.zeta_err),
            v_err: g(&o.v_err),
        }
    }

    /// The outcome of vehicle `v` in lane `i`, as `sim::fleet::Agent::step` returns it.
    fn outcome(&self, v: usize, i: usize) -> StepOutcome {
        let (o, t) = (&self.outcomes[v], &self.targets[v]);
        let g = |x: &[[f64; LANES]; 3]| Vector3::new(x[0][i], x[1][i], x[2][i]);
        StepOutcome {
            state: State { p: g(&o.x.p), v: g(&o.x.v), zeta: g(&o.x.zeta), eta: g(&o.x.eta) },
            target: Target { p: g(&t.p), v: g(&t.v), a: g(&t.a), psi_rad: t.psi[i] },
            output: ControlOutput {
                command: Command { thrust_n: o.thrust_cmd[i], torque_nm: g(&o.torque_cmd) },
                specific_thrust: g(&o.specific_thrust),
                zeta_d: g(&o.zeta_d),
                p_err: g(&o.p_err),
                v_err: g(&o.v_err),
                zeta_err: g(&o.zeta_err),
            },
            record: StepRecord {
                applied: Actuation {
                    thrust_n: o.thrust[i],
                    torque_nm: g(&o.torque),
                    omega_r_rad_s: o.omega_r[i],
                    rotor_rad_s: [o.rotor[0][i], o.rotor[1][i], o.rotor[2][i], o.rotor[3][i]],
                },
                derivative: StateDot { p: g(&o.x.v), v: g(&o.dv), zeta: g(&o.x.eta), eta: g(&o.deta) },
            },
            disturbance: Disturbance { force_n: g(&o.force), torque_nm: g(&o.dist_torque) },
            fault: o.fault[i],
        }
    }
}

/// The leader's sample of lane `i` from its outcome (`sim::fleet::StepOutcome::leader_sample`).
#[inline(always)]
fn leader_sample(o: &Outcomes, i: usize) -> LeaderSample {
    let lane = |x: &L3| Vector3::new(x[0][i], x[1][i], x[2][i]);
    LeaderSample {
        p: lane(&o.x.p),
        v: lane(&o.x.v),
        a: lane(&o.dv),
        psi_rad: o.x.zeta[2][i],
        psi_rate_rad_s: o.x.eta[2][i],
        psi_acc_rad_s2: o.deta[2][i],
    }
}

/// Lane `i` of a held leader sample.
#[inline(always)]
fn held_sample(l: &LeadLanes, i: usize) -> LeaderSample {
    let lane = |x: &L3| Vector3::new(x[0][i], x[1][i], x[2][i]);
    LeaderSample {
        p: lane(&l.p),
        v: lane(&l.v),
        a: lane(&l.a),
        psi_rad: l.psi[i],
        psi_rate_rad_s: l.psi_rate[i],
        psi_acc_rad_s2: l.psi_acc[i],
    }
}

#[inline(always)]
fn set_target(t: &mut Targets, i: usize, x: &Target) {
    for a in 0..3 {
        t.p[a][i] = x.p[a];
        t.v[a][i] = x.v[a];
        t.a[a][i] = x.a[a];
    }
    t.psi[i] = x.psi_rad;
}

impl Block {
    /// A block of `worlds` (1 to [`LANES`], all of one shape); None if a world's agents do
    /// not start fresh, or the worlds differ in shape.
    pub fn new(worlds: &[&RunSpec]) -> Option<Self> {
        let first = worlds.first()?;
        // The lanes' links fly no faults (`LeaderLink::with_faults`): such worlds go to the runner.
        let faulty = worlds.iter().any(|w| !w.link_faults.is_none());
        if faulty || worlds.len() > LANES || worlds.iter().any(|w| shape(w) != shape(first)) {
            return None;
        }
        let per_world: Vec<Vec<Vec<Agent>>> = worlds.iter().map(|w| fleets(w)).collect();
        if per_world.iter().flatten().flatten().any(|a| !fresh(a)) {
            return None;
        }
        let mut fleets: Vec<Fleet> = (0..per_world[0].len())
            .map(|f| {
                let agents: Vec<Vec<Agent>> = per_world.iter().map(|w| w[f].clone()).collect();
                Fleet::new(&agents, worlds)
            })
            .collect();
        let mut attitude = AttitudeSines::default();
        for slot in fleets.iter_mut().flat_map(|f| f.slots.iter_mut()) {
            for i in 0..LANES {
                if let Some(s) = &slot.disturbance[i].attitude {
                    slot.attitude_id[i] = Some(attitude.add(s));
                }
            }
        }
        let metrics: Vec<MetricsObserver> = worlds
            .iter()
            .map(|spec| {
                let roles: Vec<Role> = spec.agents(false).iter().map(|a| a.role).collect();
                MetricsObserver::new(&roles, &spec.hinf_design, &spec.params, &spec.pulses(), spec.duration_s)
            })
            .collect();
        let stats = stats::BlockStats::new(fleets[0].slots.len(), &metrics);
        let references: Vec<Reference> =
            (0..LANES).map(|i| worlds[i.min(worlds.len() - 1)].scenario.reference.clone()).collect();
        let same_reference = lane_fn(|i| (0..i).find(|&j| references[j] == references[i]).unwrap_or(i));
        let sh = shape(first);
        Some(Self {
            same_reference,
            lead: Targets::default(),
            attitude,
            isa: Isa::best(),
            twin: sh.twin.then_some(1),
            pulse_free: sh.pulse_free.then_some(1 + usize::from(sh.twin)),
            fork_step: worlds.iter().map(|w| w.pulse_fork_step()).min().unwrap_or(u64::MAX),
            forked: false,
            retired: false,
            keep_twins: false,
            worlds: worlds.len(),
            steps: first.steps(),
            dt_s: first.dt_s,
            references,
            fleets,
            metrics,
            stats,
        })
    }

    /// Steps `k` of every fleet of every world and feeds the metrics.
    pub fn step(&mut self, k: u64) {
        self.isa.step(self, k);
    }

    /// The block step with the instruction set of the caller, everything inlined into it
    /// (the [`Isa`] variants compile it with their target features).
    #[inline(always)]
    fn step_here(&mut self, k: u64) {
        let t_s = k as f64 * self.dt_s;
        let lead = &mut self.lead;
        for (i, r) in self.references.iter().enumerate() {
            let j = self.same_reference[i];
            if j < i {
                for a in 0..3 {
                    lead.p[a][i] = lead.p[a][j];
                    lead.v[a][i] = lead.v[a][j];
                    lead.a[a][i] = lead.a[a][j];
                }
                lead.psi[i] = lead.psi[j];
            } else {
                set_target(lead, i, &r.sample(t_s));
            }
        }
        // Every vehicle of the block feeling the same sinusoid feels the same torque now.
        self.attitude.at(t_s);
        if let Some(f) = self.pulse_free.filter(|_| !self.forked && k >= self.fork_step) {
            let (main, twins) = self.fleets.split_at_mut(1);
            twins[f - 1].fork_from(&main[0]);
            self.forked = true;
        }
        // Looked at now and then: the step it stops at changes no result, only the work.
        if self.forked && !self.retired && !self.keep_twins && k.is_multiple_of(RETIRE_EVERY) {
            self.retired = !self.metrics.iter().any(|m| m.needs_response(t_s));
        }
        for f in 0..self.fleets.len() {
            if self.flying(f) == f && !(self.retired && self.pulse_free == Some(f)) {
                self.fleets[f].step(k, self.dt_s, self.attitude.values(), &self.lead);
            }
        }
        self.observe(t_s);
    }

    /// The fleet that stands for fleet `f` now: the disturbed one for the pulse-free twin
    /// before its fork (the same outcomes, bit for bit), `f` itself otherwise.
    fn flying(&self, f: usize) -> usize {
        if self.pulse_free == Some(f) && !self.forked {
            0
        } else {
            f
        }
    }

    /// The position of vehicle `v` of the disturbed fleet in world `i` after step `k` began
    /// (its state at `t_k`, as [`Block::outcome`] gives it).
    pub fn position(&self, v: usize, i: usize) -> Vector3<f64> {
        let p = &self.fleets[0].outcomes[v].x.p;
        Vector3::new(p[0][i], p[1][i], p[2][i])
    }

    /// The outcome of step `k` (the last stepped) of vehicle `v` of fleet `f` (0: disturbed,
    /// then the undisturbed and the pulse-free twin when they fly) in world `i`; the
    /// pulse-free twin's last step once it has stopped (not under [`Block::run_observed`]).
    pub fn outcome(&self, f: usize, v: usize, i: usize) -> StepOutcome {
        self.fleets[self.flying(f)].outcome(v, i)
    }

    /// Every step to the end.
    pub fn run(&mut self) {
        for k in 0..self.steps {
            self.step(k);
        }
    }

    /// [`Block::run`], also handing every step of world `i` to each of `observers[i]` (a log,
    /// figures) as the frame `sim::runner::run` would give them.
    pub fn run_observed(&mut self, observers: &mut [Vec<&mut dyn Observer>]) {
        let mut frames: [Vec<StepOutcome>; 3] = Default::default();
        self.keep_twins = true;
        for k in 0..self.steps {
            self.step(k);
            let t_s = k as f64 * self.dt_s;
            for (i, world) in observers.iter_mut().enumerate().take(self.worlds) {
                if world.is_empty() {
                    continue;
                }
                for (f, frame) in frames.iter_mut().enumerate().take(self.fleets.len()) {
                    let fleet = &self.fleets[self.flying(f)];
                    frame.clear();
                    frame.extend((0..fleet.slots.len()).map(|v| fleet.outcome(v, i)));
                }
                let frame = Frame {
                    k,
                    t_s,
                    outcomes: &frames[0],
                    twin: self.twin.map(|f| frames[f].as_slice()),
                    pulse_free: self.pulse_free.map(|f| frames[f].as_slice()),
                };
                for o in world.iter_mut() {
                    o.observe(&frame);
                }
            }
        }
    }

    /// The metrics of every world of the block, in order.
    pub fn finish(mut self) -> Vec<RunMetrics> {
        self.absorb_stats();
        self.metrics.into_iter().map(MetricsObserver::finish).collect()
    }
}
