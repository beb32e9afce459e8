//! The distance between members as flown, from their published states: the minimum over the
//! mission, and the minimum during each formation transition next to the one planned
//! (`transition::Transition::min_separation_m`).
//!
//! States of the same control step are compared (every agent publishes on the same multiples
//! of `publish_every_steps`; in realtime their clocks start within milliseconds of each other).
//! Only the last [`KEEP_STEPS`] steps are kept, so a late or lost state costs nothing.

use std::collections::BTreeMap;

use serde::Serialize;
use wire::{AgentId, AgentState};

/// Steps of positions kept for comparison (2 s at the 1 ms control step).
pub const KEEP_STEPS: u64 = 2000;
/// A transition's separation is watched this long after its planned end (s): the members
/// settle on their new slots.
pub const SETTLE_S: f64 = 2.0;

/// One formation transition in the `Completed` metrics.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TransitionReport {
    pub epoch: u64,
    /// Mission time it started (s): exact in lockstep, the coordinator's estimate in realtime.
    pub start_s: f64,
    pub duration_s: f64,
    /// Closest approach of the planned straight paths (m); `None` with fewer than two members.
    pub planned_min_separation_m: Option<f64>,
    /// Closest approach flown from the start to `SETTLE_S` after the end (m).
    pub flown_min_separation_m: Option<f64>,
}

#[derive(Debug, Clone, Default)]
pub struct Separation {
    by_step: BTreeMap<u64, Vec<(AgentId, [f64; 3])>>,
    min_m: Option<f64>,
    transitions: Vec<TransitionReport>,
}

fn min_some(a: Option<f64>, b: f64) -> Option<f64> {
    Some(a.map_or(b, |a| a.min(b)))
}

impl Separation {
    pub fn begin_transition(&mut self, epoch: u64, start_s: f64, duration_s: f64, planned_min_m: f64) {
        self.transitions.push(TransitionReport {
            epoch,
            start_s,
            duration_s,
            planned_min_separation_m: planned_min_m.is_finite().then_some(planned_min_m),
            flown_min_separation_m: None,
        });
    }

    /// Folds in a member's state.
    pub fn observe(&mut self, s: &AgentState) {
        let p = [s.state[0], s.state[1], s.state[2]];
        let here = self.by_step.entry(s.step).or_default();
        here.retain(|(agent, _)| *agent != s.agent);
        let closest = here
            .iter()
            .map(|(_, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
            .reduce(f64::min);
        here.push((s.agent, p));
        while self.by_step.first_key_value().is_some_and(|(k, _)| k + KEEP_STEPS < s.step) {
            self.by_step.pop_first();
        }
        let Some(d) = closest else { return };
        self.min_m = min_some(self.min_m, d);
        for t in &mut self.transitions {
            if s.time_s >= t.start_s && s.time_s <= t.start_s + t.duration_s + SETTLE_S {
                t.flown_min_separation_m = min_some(t.flown_min_separation_m, d);
            }
        }
    }

    pub fn min_m(&self) -> Option<f64> {
        self.min_m
    }

    pub fn transitions(&self) -> &[TransitionReport] {
        &self.transitions
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(agent: u32, step: u64, x: f64) -> AgentState {
        let mut s = AgentState { role: wire::Role::Follower, ..AgentState::at_rest(AgentId(agent), 1, step) };
        s.state[0] = x;
        s
    }

    #[test]
    fn only_states_of_the_same_step_are_compared_and_transitions_keep_their_own_minimum() {
        let mut sep = Separation::default();
        sep.observe(&at(1, 0, 0.0));
        sep.observe(&at(2, 10, 0.1));
        assert_eq!(sep.min_m(), None, "different steps");
        sep.observe(&at(1, 10, 1.0));
        assert!((sep.min_m().expect("compared") - 0.9).abs() < 1e-12);
        sep.begin_transition(2, 1.0, 1.0, 0.7);
        sep.observe(&at(1, 1500, 0.0));
        sep.observe(&at(2, 1500, 1.5));
        sep.observe(&at(1, 9000, 0.0));
        sep.observe(&at(2, 9000, 0.2));
        let t = &sep.transitions()[0];
        assert_eq!(t.flown_min_separation_m, Some(1.5), "the 0.2 m came after the window");
        assert_eq!(t.planned_min_separation_m, Some(0.7));
        assert!((sep.min_m().expect("min") - 0.2).abs() < 1e-12);
        assert!(sep.by_step.len() <= 2, "old steps pruned");
    }
}
