//! The offline runner: steps every agent once per control step, leader first, and hands
//! each step to observers (metrics, log, figures). Runs the undisturbed twin alongside when
//! the run has disturbance signals (its circumstance's, wind or gusts) and asks for the
//! empirical L2 gain ([`RunSpec::flies_twin`]); and, when it has force pulses, the pulse-free
//! twin, forked from the flown fleet at the first pulse's onset ([`RunSpec::pulse_fork_step`]).

use crate::fleet::{Agent, LeaderLink, Role, StepOutcome};
use crate::metrics::{MetricsObserver, RunMetrics};
use crate::mission::RunSpec;
use control::Target;

/// One control step of the whole fleet.
pub struct Frame<'a> {
    pub k: u64,
    pub t_s: f64,
    /// Index 0 is the leader.
    pub outcomes: &'a [StepOutcome],
    /// The same step of the undisturbed twin, when one runs.
    pub twin: Option<&'a [StepOutcome]>,
    /// The same step of the twin that has every disturbance but the force pulses, when the
    /// run has pulses: the difference is the pulse response alone. Before the first pulse the
    /// twin is the flown fleet itself (the same bits), and this is `outcomes`.
    pub pulse_free: Option<&'a [StepOutcome]>,
}

pub trait Observer {
    fn observe(&mut self, frame: &Frame<'_>);
}

/// A fleet being stepped: the agents, one leader link per follower, and the hold targets
/// used before a follower has a leader sample. A clone continues exactly as the original
/// would: every piece of state a step reads is in it (the link's fault generator too).
#[derive(Clone)]
pub(crate) struct Fleet {
    agents: Vec<Agent>,
    links: Vec<LeaderLink>,
    holds: Vec<Target>,
    pub(crate) outcomes: Vec<StepOutcome>,
}

impl Fleet {
    pub(crate) fn new(agents: Vec<Agent>, spec: &RunSpec) -> Self {
        let links = agents
            .iter()
            .skip(1)
            .enumerate()
            .map(|(i, _)| {
                LeaderLink::new(spec.delay_steps, spec.exchange_every_steps)
                    .with_faults(&spec.link_faults, i as u64)
            })
            .collect();
        let holds = agents.iter().map(|a| Target::hold(a.vehicle.state.p, a.vehicle.state.zeta[2])).collect();
        Self { outcomes: Vec::with_capacity(agents.len()), agents, links, holds }
    }

    pub(crate) fn step(&mut self, k: u64, t_s: f64, spec: &RunSpec) {
        self.outcomes.clear();
        let dt = spec.dt_s;
        let (leader, followers) = self.agents.split_at_mut(1);
        let lead = leader[0].step(k, &spec.scenario.reference.sample(t_s), dt);
        let sample = lead.leader_sample();
        self.outcomes.push(lead);
        for (i, agent) in followers.iter_mut().enumerate() {
            let link = &mut self.links[i];
            link.publish(k, sample);
            let target = match agent.role {
                Role::Follower(g) => {
                    let held = link.at(k).map(|l| agent.controller.law.leader_sample(l));
                    Agent::follower_target(&g, held.as_ref(), &self.holds[i + 1])
                }
                Role::Leader => self.holds[i + 1],
            };
            self.outcomes.push(agent.step(k, &target, dt));
        }
    }
}

/// Runs `spec` with metrics and any `extra` observers; returns the metrics.
pub fn evaluate(spec: &RunSpec, extra: &mut [&mut dyn Observer]) -> RunMetrics {
    let roles: Vec<Role> = spec.agents(false).iter().map(|a| a.role).collect();
    let mut metrics =
        MetricsObserver::new(&roles, &spec.hinf_design, &spec.params, &spec.pulses(), spec.duration_s);
    let mut observers: Vec<&mut dyn Observer> = Vec::with_capacity(extra.len() + 1);
    observers.push(&mut metrics);
    for o in extra.iter_mut() {
        observers.push(&mut **o);
    }
    run(spec, &mut observers);
    metrics.finish()
}

/// Runs `spec` to the end, calling every observer on every step.
pub fn run(spec: &RunSpec, observers: &mut [&mut dyn Observer]) {
    let mut main = Fleet::new(spec.agents(true), spec);
    let mut twin = spec.flies_twin().then(|| Fleet::new(spec.agents(false), spec));
    let fork = spec.flies_pulse_free().then(|| spec.pulse_fork_step());
    let mut pulse_free: Option<Fleet> = None;
    for k in 0..spec.steps() {
        let t_s = k as f64 * spec.dt_s;
        if fork == Some(k) {
            pulse_free = Some(main.without_pulses());
        }
        main.step(k, t_s, spec);
        for fleet in [twin.as_mut(), pulse_free.as_mut()].into_iter().flatten() {
            fleet.step(k, t_s, spec);
        }
        let frame = Frame {
            k,
            t_s,
            outcomes: &main.outcomes,
            twin: twin.as_ref().map(|t| t.outcomes.as_slice()),
            pulse_free: fork.map(|_| pulse_free.as_ref().unwrap_or(&main).outcomes.as_slice()),
        };
        for o in observers.iter_mut() {
            o.observe(&frame);
        }
    }
}

impl Fleet {
    /// The pulse-free twin forked from this fleet: the same agents, controllers and links,
    /// without force pulses. Exact at any step before the first pulse's onset, when the twin
    /// flown from the start would be this fleet bit for bit.
    pub(crate) fn without_pulses(&self) -> Self {
        let mut twin = self.clone();
        for a in &mut twin.agents {
            a.disturbance.pulses.clear();
        }
        twin
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fleet::{LinkFaults, Loss};
    use crate::mission::ControllerKind;
    use crate::scenario::{Circumstance, Scenario};
    use std::collections::hash_map::DefaultHasher;
    use std::hash::{Hash, Hasher};

    /// `run` as it was before the fork: the pulse-free twin flown from step 0.
    fn run_unforked(spec: &RunSpec, observers: &mut [&mut dyn Observer]) {
        let mut main = Fleet::new(spec.agents(true), spec);
        let mut twin = spec.flies_twin().then(|| Fleet::new(spec.agents(false), spec));
        let mut pulse_free = spec.flies_pulse_free().then(|| {
            let mut agents = spec.agents(true);
            for a in &mut agents {
                a.disturbance.pulses.clear();
            }
            Fleet::new(agents, spec)
        });
        for k in 0..spec.steps() {
            let t_s = k as f64 * spec.dt_s;
            main.step(k, t_s, spec);
            for fleet in [twin.as_mut(), pulse_free.as_mut()].into_iter().flatten() {
                fleet.step(k, t_s, spec);
            }
            let frame = Frame {
                k,
                t_s,
                outcomes: &main.outcomes,
                twin: twin.as_ref().map(|t| t.outcomes.as_slice()),
                pulse_free: pulse_free.as_ref().map(|t| t.outcomes.as_slice()),
            };
            for o in observers.iter_mut() {
                o.observe(&frame);
            }
        }
    }

    /// The bits of the floats every frame hands over (state, command, applied actuation,
    /// derivative and disturbance of every vehicle of every fleet), hashed; and the number of
    /// frames that had a pulse-free twin.
    #[derive(Default)]
    struct Frames(DefaultHasher, u64);

    impl Frames {
        fn add(&mut self, fleet: &[StepOutcome]) {
            for o in fleet {
                let (r, c) = (&o.record, &o.output.command);
                let vectors = [
                    c.torque_nm,
                    r.applied.torque_nm,
                    r.derivative.v,
                    r.derivative.eta,
                    o.disturbance.force_n,
                ];
                let floats = o.state.to_array().into_iter().chain([
                    c.thrust_n,
                    r.applied.thrust_n,
                    r.applied.omega_r_rad_s,
                ]);
                for x in floats.chain(vectors.iter().flat_map(|v| v.iter().copied())) {
                    x.to_bits().hash(&mut self.0);
                }
                o.fault.hash(&mut self.0);
            }
        }
    }

    impl Observer for Frames {
        fn observe(&mut self, f: &Frame<'_>) {
            f.k.hash(&mut self.0);
            for fleet in [Some(f.outcomes), f.twin, f.pulse_free].into_iter().flatten() {
                self.add(fleet);
            }
            self.1 += u64::from(f.pulse_free.is_some());
        }
    }

    /// The metrics (every float, `Debug`), the frames' hash and how many had a pulse-free twin.
    fn flown(spec: &RunSpec, fly: fn(&RunSpec, &mut [&mut dyn Observer])) -> (String, u64, u64) {
        let roles: Vec<Role> = spec.agents(false).iter().map(|a| a.role).collect();
        let mut metrics =
            MetricsObserver::new(&roles, &spec.hinf_design, &spec.params, &spec.pulses(), spec.duration_s);
        let mut frames = Frames::default();
        fly(spec, &mut [&mut metrics, &mut frames]);
        (format!("{:?}", metrics.finish()), frames.0.finish(), frames.1)
    }

    /// Pulsed worlds of every kind the fork must copy: each law (the IBS integral, hinf-i's
    /// observer and feedforward), delayed and sample-and-hold links, lossy and jittery ones
    /// (their generators), several followers, wind and gusts, campaign worlds with pulses at
    /// random times and on followers too, and the undisturbed twin on and off.
    fn pulsed_worlds() -> Vec<RunSpec> {
        let mut out = Vec::new();
        for (i, kind) in ControllerKind::ALL.into_iter().enumerate() {
            let mut s = RunSpec::new(
                Scenario::named("path1").expect("known"),
                Circumstance::Disturbed,
                kind,
                1 + i % 3,
            )
            .expect("gains");
            s.duration_s = 24.0;
            s.delay_steps = [0, 7, 30, 3][i];
            s.exchange_every_steps = [1, 1, 10, 4][i];
            if i == 1 {
                s.link_faults = LinkFaults { jitter_frac: 0.3, loss: Loss::bursty(0.1, 4.0), seed: 9 };
            }
            if i == 2 {
                s.gusts = Some(plant::Gusts { amplitude_n: [0.3, 0.3, 0.1], period_s: 0.7, seed: 5 });
                s.l2_gain = false;
            }
            out.push(s);
        }
        let text = include_str!("../../campaign.toml");
        let campaign =
            crate::campaign::CampaignConfig::from_toml(text).expect("parses").validate().expect("valid");
        for sample in 0..3 {
            for mut s in campaign.sample(sample).expect("sample") {
                // A few seconds past the first pulse: the fork and what follows it.
                s.duration_s = (s.pulse_fork_step() as f64 * s.dt_s + 6.0).min(s.duration_s);
                out.push(s);
            }
        }
        // A world whose follower is pulsed before the leader: the fork comes at the first
        // pulse of any vehicle.
        let mut early = out[out.len() - 1].clone();
        if let Some(w) = early.world.as_mut() {
            let mut pulse = w.vehicles[0].disturbance.pulses[0];
            pulse.start_s = 3.0;
            w.vehicles[1].disturbance.pulses.push(pulse);
        }
        early.duration_s = 20.0;
        early.l2_gain = true;
        out.push(early);
        out
    }

    #[test]
    fn the_forked_pulse_free_twin_flies_the_same_bits_as_one_flown_from_the_start() {
        for (i, spec) in pulsed_worlds().iter().enumerate() {
            let fork = spec.pulse_fork_step();
            assert!(fork > 0 && fork < spec.steps(), "world {i}: the fork is inside the flight ({fork})");
            let (forked, unforked) = (flown(spec, run), flown(spec, run_unforked));
            assert_eq!(forked.0, unforked.0, "world {i}: metrics");
            assert_eq!(forked.1, unforked.1, "world {i}: frames");
            assert_eq!(forked.2, spec.steps(), "world {i}: every frame has the pulse-free twin");
            assert_eq!(forked, unforked);
        }
    }

    #[test]
    fn without_the_l2_gain_no_twin_flies_and_nothing_else_changes() {
        for (i, mut spec) in
            pulsed_worlds().into_iter().enumerate().filter(|(_, s)| s.has_disturbance_signal())
        {
            spec.l2_gain = true;
            let with = evaluate(&spec, &mut []);
            spec.l2_gain = false;
            let without = evaluate(&spec, &mut []);
            assert!(with.vehicles.iter().all(|v| v.l2_gain.is_some()), "world {i}");
            assert!(without.vehicles.iter().all(|v| v.l2_gain.is_none()), "world {i}");
            let mut cleared = with.clone();
            for v in &mut cleared.vehicles {
                v.l2_gain = None;
            }
            assert_eq!(format!("{cleared:?}"), format!("{without:?}"), "world {i}");
        }
    }
}
