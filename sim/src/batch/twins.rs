//! Which fleets a block flies, and when: the worlds' [`Shape`] (what a block's worlds share),
//! [`plan`] (the blocks), [`fleets`] (the agents of the disturbed run and of its twins, as
//! `sim::runner::run` builds them) and the pulse-free twin's fork ([`Fleet::fork_from`]).
//!
//! The pulse-free twin is not flown before the block's first pulse onset
//! ([`RunSpec::pulse_fork_step`] of every world): until then it is the disturbed fleet bit for
//! bit, so at that step it becomes a copy of it, with its own (pulse-free) disturbance models.
//! Nor is it flown once no world reads a pulse response any more (every pulse recovered or
//! past its window: `MetricsObserver::needs_response`), unless observers are handed its frames.

use super::lanes::{LawKind, Slot};
use super::Fleet;
use crate::fleet::Agent;
use crate::mission::RunSpec;
use control::Controller;
use plant::Vehicle;
use std::collections::HashMap;

/// What worlds must share to be stepped in one block.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub(super) struct Shape {
    steps: u64,
    dt_bits: u64,
    laws: Vec<LawKind>,
    pub(super) twin: bool,
    pub(super) pulse_free: bool,
}

pub(super) fn shape(spec: &RunSpec) -> Shape {
    Shape {
        steps: spec.steps(),
        dt_bits: spec.dt_s.to_bits(),
        laws: spec.controllers.iter().map(|k| LawKind::of(&spec.law(*k))).collect(),
        twin: spec.flies_twin(),
        pulse_free: spec.flies_pulse_free(),
    }
}

/// Blocks of at most [`super::LANES`] indices into `specs`, each of one shape, in first-seen
/// order.
pub fn plan(specs: &[RunSpec]) -> Vec<Vec<usize>> {
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut index: HashMap<Shape, usize> = HashMap::new();
    for (i, spec) in specs.iter().enumerate() {
        let g = *index.entry(shape(spec)).or_insert_with(|| {
            groups.push(Vec::new());
            groups.len() - 1
        });
        groups[g].push(i);
    }
    groups
        .into_iter()
        .flat_map(|g| g.chunks(super::LANES).map(<[usize]>::to_vec).collect::<Vec<_>>())
        .collect()
}

/// The agents of the fleets the runner flies for `spec`: disturbed, undisturbed twin,
/// pulse-free twin (the twins when they fly). The pulse-free twin's agents give its fleet its
/// disturbance models; its state is forked from the disturbed fleet's.
pub(super) fn fleets(spec: &RunSpec) -> Vec<Vec<Agent>> {
    let mut out = vec![spec.agents(true)];
    if spec.flies_twin() {
        out.push(spec.agents(false));
    }
    if spec.flies_pulse_free() {
        let mut agents = spec.agents(true);
        for a in &mut agents {
            a.disturbance.pulses.clear();
        }
        out.push(agents);
    }
    out
}

/// Whether an agent starts as the lanes assume: a fresh vehicle and controller.
pub(super) fn fresh(a: &Agent) -> bool {
    let c = &a.controller;
    a.vehicle == Vehicle::new(a.vehicle.params, a.vehicle.state)
        && *c == Controller::new(c.law, c.attitude, c.model, c.dt_s)
}

impl Fleet {
    /// Makes this fleet (the pulse-free twin) a copy of `main` (the disturbed fleet) before the
    /// step about to fly, in every lane: each vehicle's state and rotor residual, its
    /// controller's gains and state, and the leader links and targets. It keeps its own
    /// disturbance models (the disturbed ones but for the pulses) and what derives from them.
    /// Exact when no lane's pulse has begun: then the twin flown from the start would hold
    /// these very bits. The destructuring names every field, so that a new one must be
    /// placed on one side or the other.
    pub(super) fn fork_from(&mut self, main: &Fleet) {
        for (mine, theirs) in self.slots.iter_mut().zip(&main.slots) {
            let Slot {
                law,
                p,
                v,
                zeta,
                eta,
                omega_r,
                plant,
                ctrl,
                disturbance: _,
                forcing: _,
                attitude_id: _,
            } = theirs;
            mine.law = *law;
            (mine.p, mine.v, mine.zeta, mine.eta, mine.omega_r) = (*p, *v, *zeta, *eta, *omega_r);
            mine.plant = *plant;
            mine.ctrl.clone_from(ctrl);
        }
        let Fleet {
            slots: _,
            links,
            direct,
            geometry,
            delta,
            ideal,
            ring,
            ringed,
            held,
            held_some,
            lead_psi,
            holds,
            targets,
            outcomes,
        } = main;
        self.links.clone_from(links);
        self.ring.clone_from(ring);
        (self.ringed, self.held, self.held_some) = (*ringed, *held, *held_some);
        self.direct = *direct;
        self.geometry.clone_from(geometry);
        self.delta.clone_from(delta);
        self.ideal.clone_from(ideal);
        self.lead_psi = *lead_psi;
        self.holds.clone_from(holds);
        self.targets.clone_from(targets);
        self.outcomes.clone_from(outcomes);
    }
}
