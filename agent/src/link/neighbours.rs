//! [`Neighbours`] (the separation check's view of the other agents) and [`BeaconGate`] (which
//! of this agent's states go out as its beacon for theirs).

use std::collections::HashMap;
use std::sync::{Mutex, MutexGuard};
use std::time::Instant;

use nalgebra::Vector3;
use wire::{AgentId, AgentState, Mode};

use crate::mode::{Aloft, Neighbour, SILENT_AFTER_S};

/// Agents whose newest state [`Neighbours`] keeps at most (beyond it, new ones are ignored
/// until the mission changes): a forged flood of ids cannot grow the agent's memory.
pub const MAX_NEIGHBOURS: usize = 4096;
/// A neighbour's state further than this from the agent's own mission time is not compared
/// (s): lockstep agents may be a tick window apart, and a heartbeat's time stands still.
pub const NEIGHBOUR_MAX_SKEW_S: f64 = 0.1;

#[derive(Debug, Clone, Copy)]
struct Seen {
    mission: u64,
    time_s: f64,
    mode: Mode,
    p: Vector3<f64>,
    v: Vector3<f64>,
    /// When it arrived (an isolated leader hears nobody: [`Neighbours::last_heard`]).
    arrived: Instant,
}

/// The newest state of every other agent, written by the zenoh callback of every beacon of
/// the prefix, read by the stepping thread on exchange steps.
#[derive(Debug)]
pub struct Neighbours {
    me: AgentId,
    seen: Mutex<HashMap<AgentId, Seen>>,
}

impl Neighbours {
    #[must_use]
    pub fn new(me: AgentId) -> Self {
        Self { me, seen: Mutex::new(HashMap::new()) }
    }

    fn lock(&self) -> MutexGuard<'_, HashMap<AgentId, Seen>> {
        // Plain values: a panic elsewhere mid-insert leaves nothing half-written that matters.
        self.seen.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Records a (plausible, already checked) state of another agent.
    pub fn offer(&self, state: &AgentState) {
        if state.agent == self.me {
            return;
        }
        let s = &state.state;
        let seen = Seen {
            mission: state.mission,
            time_s: state.time_s,
            mode: state.mode,
            p: Vector3::new(s[0], s[1], s[2]),
            v: Vector3::new(s[3], s[4], s[5]),
            arrived: Instant::now(),
        };
        let mut map = self.lock();
        if map.len() >= MAX_NEIGHBOURS && !map.contains_key(&state.agent) {
            map.retain(|_, old| old.mission == state.mission);
            if map.len() >= MAX_NEIGHBOURS {
                return;
            }
        }
        map.insert(state.agent, seen);
    }

    /// When the newest state of another agent flying `mission` arrived; `None` before any.
    pub fn last_heard(&self, mission: u64) -> Option<Instant> {
        self.lock().values().filter(|s| s.mission == mission).map(|s| s.arrived).max()
    }

    /// The neighbours flying `mission` near mission time `t_s`, moved to `t_s` at their
    /// velocity; and those whose states stopped coming ([`SILENT_AFTER_S`] behind `t_s`) and
    /// that may still be in the air (not `Landed`, not longer ago than `aloft` allows), where
    /// they were last seen.
    pub fn at(&self, mission: u64, t_s: f64, aloft: &Aloft) -> Vec<Neighbour> {
        self.lock()
            .iter()
            .filter(|(_, s)| s.mission == mission)
            .filter_map(|(agent, s)| {
                let lag_s = t_s - s.time_s;
                if lag_s.abs() <= NEIGHBOUR_MAX_SKEW_S {
                    Some(Neighbour { agent: *agent, p: s.p + s.v * lag_s, v: s.v, silent: false })
                } else if lag_s > SILENT_AFTER_S && lag_s <= aloft.bound_s(s.p.z) && s.mode != Mode::Landed {
                    Some(Neighbour { agent: *agent, p: s.p, v: Vector3::zeros(), silent: true })
                } else {
                    None
                }
            })
            .collect()
    }
}

/// Which of the agent's states also go out as its beacon (`wire::keys::Key::Beacon`): one per
/// [`wire::BEACON_PERIOD_S`] of mission time, and at once whenever the mission, epoch or mode
/// changes or mission time goes back (a new flight), so that neighbours see a hold or a landing
/// without waiting. A function of the states alone: in lockstep the same states are beacons in
/// every run.
#[derive(Debug, Default)]
pub struct BeaconGate {
    last: Option<(u64, u64, Mode, f64)>,
}

impl BeaconGate {
    /// Whether `state` is a beacon (and, if so, the one the next period counts from).
    pub fn due(&mut self, state: &AgentState) -> bool {
        let now = (state.mission, state.epoch, state.mode, state.time_s);
        let due = self.last.is_none_or(|(mission, epoch, mode, time_s)| {
            (mission, epoch, mode) != (now.0, now.1, now.2)
                || state.time_s < time_s
                || state.time_s - time_s >= wire::BEACON_PERIOD_S - 1e-9
        });
        if due {
            self.last = Some(now);
        }
        due
    }
}
