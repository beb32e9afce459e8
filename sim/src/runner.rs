//! The offline runner: steps every agent once per control step, leader first, and hands
//! each step to observers (metrics, log, figures). Runs the undisturbed twin alongside when
//! the run has disturbance signals (its circumstance's, wind or gusts), for the empirical L2 gain.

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
    /// run has pulses: the difference is the pulse response alone.
    pub pulse_free: Option<&'a [StepOutcome]>,
}

pub trait Observer {
    fn observe(&mut self, frame: &Frame<'_>);
}

/// A fleet being stepped: the agents, one leader link per follower, and the hold targets
/// used before a follower has a leader sample.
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
    let mut twin = spec.has_disturbance_signal().then(|| Fleet::new(spec.agents(false), spec));
    let mut pulse_free = (!spec.pulses().is_empty()).then(|| {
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
