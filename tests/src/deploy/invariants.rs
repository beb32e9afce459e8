//! Checks and measurements on a recorded run ([`Record`]s in arrival order), pure functions
//! unit-tested on hand-made logs: the invariants of issue 12 (one leader per epoch, never two
//! agents leading at once, every acknowledged command applied, minimum separation) and the
//! timings behind RELIABILITY.md's figures. Times are arrival times at the recorder
//! ([`super::faults::wall_us`]), the clock faults are stamped with.

use std::collections::{BTreeMap, BTreeSet};

use wire::{AgentId, EventKind, Lifecycle, Mode, Role};

use super::record::{Payload, Record};

/// A broken invariant: when (arrival time) and what.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    pub at_us: u64,
    pub what: String,
}

/// An agent counts as leading at `t` when its newest state at most this old says so: a
/// stopped or cut leader's last state does not lead forever. Ten exchange periods at 100 Hz.
pub const LEADING_FRESH_US: u64 = 100_000;

/// Per mission and epoch, at most one agent is assigned the lead and at most one publishes
/// states as its leader.
#[must_use]
pub fn one_leader_per_epoch(log: &[Record]) -> Vec<Violation> {
    let mut assigned: BTreeMap<(u64, u64), BTreeSet<AgentId>> = BTreeMap::new();
    let mut stated: BTreeMap<(u64, u64), BTreeSet<AgentId>> = BTreeMap::new();
    let mut out = Vec::new();
    for r in log {
        let (set, key, agent, how) = match &r.what {
            Payload::Assignment(a) if a.role == Role::Leader => {
                (&mut assigned, (a.mission, a.epoch), a.agent, "assigned")
            }
            Payload::State(s) if s.role == Role::Leader => {
                (&mut stated, (s.mission, s.epoch), s.agent, "leading")
            }
            _ => continue,
        };
        let leaders = set.entry(key).or_default();
        if leaders.insert(agent) && leaders.len() == 2 {
            out.push(Violation {
                at_us: r.t_us,
                what: format!("mission {} epoch {}: two leaders {how}: {leaders:?}", key.0, key.1),
            });
        }
    }
    out
}

/// Never two agents leading the same mission at once under the same epoch ("leading": a state
/// in `Flying` as the leader; "at once": both newest states saying so are at most
/// [`LEADING_FRESH_US`] old). An agent leading under an
/// epoch older than the newest one assigned (a leader that was stopped or cut off and came
/// back) may do so for at most `superseded_max_us`, the time it has to take the new epoch.
#[must_use]
pub fn never_two_leading(log: &[Record], superseded_max_us: u64) -> Vec<Violation> {
    // mission -> agent -> (arrival, epoch) of its newest state, if it led.
    let mut leading: BTreeMap<u64, BTreeMap<AgentId, (u64, u64)>> = BTreeMap::new();
    // mission -> (epoch, since)
    let mut newest_epoch: BTreeMap<u64, (u64, u64)> = BTreeMap::new();
    // (mission, agent) -> first arrival of its current run of superseded leading.
    let mut superseded_since: BTreeMap<(u64, AgentId), u64> = BTreeMap::new();
    let mut reported: BTreeSet<(u64, AgentId, u64)> = BTreeSet::new();
    let mut out = Vec::new();
    for r in log {
        match &r.what {
            Payload::Assignment(a) => {
                let e = newest_epoch.entry(a.mission).or_insert((a.epoch, r.t_us));
                if a.epoch > e.0 {
                    *e = (a.epoch, r.t_us);
                }
            }
            Payload::State(s) => {
                let agents = leading.entry(s.mission).or_default();
                // A holding or landed leader flies nobody's reference: it does not lead.
                if s.role != Role::Leader || s.mode != Mode::Flying {
                    agents.remove(&s.agent);
                    superseded_since.remove(&(s.mission, s.agent));
                    continue;
                }
                agents.insert(s.agent, (r.t_us, s.epoch));
                let others: Vec<AgentId> = agents
                    .iter()
                    .filter(|(id, (t, epoch))| {
                        **id != s.agent && *epoch == s.epoch && r.t_us.saturating_sub(*t) <= LEADING_FRESH_US
                    })
                    .map(|(id, _)| *id)
                    .collect();
                for other in others {
                    let pair = if other < s.agent { (other, s.agent) } else { (s.agent, other) };
                    if reported.insert((s.mission, pair.0, s.epoch)) {
                        out.push(Violation {
                            at_us: r.t_us,
                            what: format!(
                                "mission {} epoch {}: agents {} and {} lead at once",
                                s.mission, s.epoch, pair.0, pair.1
                            ),
                        });
                    }
                }
                let newest = newest_epoch.get(&s.mission).map_or(s.epoch, |e| e.0);
                if s.epoch < newest {
                    let since = *superseded_since.entry((s.mission, s.agent)).or_insert(r.t_us);
                    if r.t_us - since > superseded_max_us && reported.insert((s.mission, s.agent, u64::MAX)) {
                        out.push(Violation {
                            at_us: r.t_us,
                            what: format!(
                                "mission {}: agent {} still leads superseded epoch {} (newest {newest}) \
                                 {} ms after it first did",
                                s.mission,
                                s.agent,
                                s.epoch,
                                (r.t_us - since) / 1000
                            ),
                        });
                    }
                } else {
                    superseded_since.remove(&(s.mission, s.agent));
                }
            }
            Payload::Event(_) => {}
        }
    }
    out
}

/// Whether `kind` ends a mission (a stop ends it `Aborted` or `Completed`).
#[must_use]
pub fn ended(kind: &EventKind) -> bool {
    matches!(kind, EventKind::MissionState(Lifecycle::Completed | Lifecycle::Aborted))
}

/// A command the client sent and the coordinator acknowledged.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// A start answered `Accepted` with this mission.
    Start {
        mission: u64,
    },
    Stop {
        mission: u64,
    },
    Reform {
        mission: u64,
    },
}

/// Every acknowledged command took effect: an accepted start flies (a state of the mission in
/// `Flying`), an acknowledged stop ends it (its `Completed` or `Aborted` event), a reform changes the
/// formation (its `FormationChanged` event); and no mission is assigned that no accepted start
/// asked for (a client's retry must not start a second one).
#[must_use]
pub fn commands_applied(log: &[Record], commands: &[(u64, Command)]) -> Vec<Violation> {
    let mut out = Vec::new();
    let mut started = BTreeSet::new();
    for (at_us, command) in commands {
        let after = log.iter().filter(|r| r.t_us >= *at_us);
        let (applied, what) = match command {
            Command::Start { mission } => {
                started.insert(*mission);
                let mut after = after;
                let flew =
                    after.any(|r| r.state().is_some_and(|s| s.mission == *mission && s.mode == Mode::Flying));
                (flew, format!("start of mission {mission} never flew"))
            }
            Command::Stop { mission } => (
                log.iter().any(|r| r.event().is_some_and(|e| e.mission == *mission && ended(&e.kind))),
                format!("stop of mission {mission} never took effect"),
            ),
            Command::Reform { mission } => {
                let mut after = after;
                let reformed = after.any(|r| {
                    r.event().is_some_and(|e| {
                        e.mission == *mission && matches!(e.kind, EventKind::FormationChanged { .. })
                    })
                });
                (reformed, format!("reform of mission {mission} never took effect"))
            }
        };
        if !applied {
            out.push(Violation { at_us: *at_us, what });
        }
    }
    // By assignments, not states: an agent still reports the mission it flew last (landed or
    // done) after a new recording began, but only a start makes the coordinator assign.
    let assigned = |r: &Record| match &r.what {
        Payload::Assignment(a) => Some(a.mission),
        _ => None,
    };
    let flown: BTreeSet<u64> = log.iter().filter_map(assigned).collect();
    for mission in flown.difference(&started) {
        let at_us = log.iter().find(|r| assigned(r) == Some(*mission)).map_or(0, |r| r.t_us);
        out.push(Violation {
            at_us,
            what: format!("mission {mission} was assigned without an accepted start"),
        });
    }
    out
}

/// The closest two airborne agents came (m), over states of the same mission and control step
/// (every agent publishes the same steps), with when and who; `None` without such a pair.
#[must_use]
pub fn min_separation(log: &[Record]) -> Option<(f64, u64, AgentId, AgentId)> {
    let airborne = |m: Mode| matches!(m, Mode::Flying | Mode::Hold | Mode::Landing);
    // (mission, step) -> (arrival, agent, position) of every airborne agent at that step.
    type Positions = Vec<(u64, AgentId, [f64; 3])>;
    let mut by_step: BTreeMap<(u64, u64), Positions> = BTreeMap::new();
    for r in log {
        if let Some(s) = r.state().filter(|s| airborne(s.mode) && s.mission > 0) {
            by_step.entry((s.mission, s.step)).or_default().push((
                r.t_us,
                s.agent,
                [s.state[0], s.state[1], s.state[2]],
            ));
        }
    }
    let mut best: Option<(f64, u64, AgentId, AgentId)> = None;
    for states in by_step.values() {
        for (i, (t, a, p)) in states.iter().enumerate() {
            for (u, b, q) in &states[i + 1..] {
                if a == b {
                    continue;
                }
                let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                if best.is_none_or(|(m, ..)| d < m) {
                    best = Some((d, (*t).max(*u), *a, *b));
                }
            }
        }
    }
    best
}

/// Formation error statistics (m) of followers flying in formation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    pub samples: usize,
    pub max_m: f64,
    pub rms_m: f64,
}

/// The formation error of every follower state in `Flying` that arrived in `[from_us, to_us)`.
#[must_use]
pub fn formation_error(log: &[Record], from_us: u64, to_us: u64) -> Option<ErrorStats> {
    let errors: Vec<f64> = log
        .iter()
        .filter(|r| r.t_us >= from_us && r.t_us < to_us)
        .filter_map(|r| r.state())
        .filter(|s| s.role == Role::Follower && s.mode == Mode::Flying)
        .filter_map(|s| s.formation_error_m)
        .collect();
    (!errors.is_empty()).then(|| ErrorStats {
        samples: errors.len(),
        max_m: errors.iter().copied().fold(0.0, f64::max),
        #[allow(clippy::cast_precision_loss)] // fewer than 2^52 samples
        rms_m: (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt(),
    })
}

/// The largest distance (m) of a leader flying in `[from_us, to_us)` from its reference
/// position `reference(time_s)` (the scenario's path): how far it drifted off its path.
pub fn leader_path_error(
    log: &[Record],
    from_us: u64,
    to_us: u64,
    reference: impl Fn(f64) -> [f64; 3],
) -> Option<f64> {
    log.iter()
        .filter(|r| r.t_us >= from_us && r.t_us < to_us)
        .filter_map(|r| r.state())
        .filter(|s| s.role == Role::Leader && s.mode == Mode::Flying)
        .map(|s| {
            let p = reference(s.time_s);
            ((p[0] - s.state[0]).powi(2) + (p[1] - s.state[1]).powi(2) + (p[2] - s.state[2]).powi(2)).sqrt()
        })
        .reduce(f64::max)
}

/// The first record at or after `from_us` that `pred` accepts: its arrival.
pub fn first_after(log: &[Record], from_us: u64, pred: impl Fn(&Record) -> bool) -> Option<u64> {
    log.iter().find(|r| r.t_us >= from_us && pred(r)).map(|r| r.t_us)
}

/// The last state of `agent` that arrived before `before_us`: its arrival.
#[must_use]
pub fn last_state_before(log: &[Record], agent: AgentId, before_us: u64) -> Option<u64> {
    log.iter()
        .rev()
        .find(|r| r.t_us < before_us && r.state().is_some_and(|s| s.agent == agent))
        .map(|r| r.t_us)
}

/// When `agent` was reported lost (its `AgentLost` event) at or after `from_us`.
#[must_use]
pub fn lost_at(log: &[Record], agent: AgentId, from_us: u64) -> Option<u64> {
    first_after(log, from_us, |r| r.event().is_some_and(|e| e.kind == EventKind::AgentLost(agent)))
}

/// The first leader change at or after `from_us`: when, and the new leader and epoch.
#[must_use]
pub fn leader_changed(log: &[Record], from_us: u64) -> Option<(u64, AgentId, u64)> {
    log.iter().filter(|r| r.t_us >= from_us).find_map(|r| match r.event()?.kind {
        EventKind::LeaderChanged { old: Some(_), new } => Some((r.t_us, new, r.event()?.epoch)),
        _ => None,
    })
}

/// When every one of `followers` had published a state in `Hold` at or after `from_us` (the
/// latest of their first holds); `None` if one never held.
#[must_use]
pub fn all_held(log: &[Record], followers: &[AgentId], from_us: u64) -> Option<u64> {
    followers
        .iter()
        .map(|f| {
            first_after(log, from_us, |r| r.state().is_some_and(|s| s.agent == *f && s.mode == Mode::Hold))
        })
        .try_fold(0, |latest, t| t.map(|t| latest.max(t)))
}

/// The first state of `agent` at or after `from_us` under `epoch` or a later one: when the old
/// leader took the new epoch.
#[must_use]
pub fn took_epoch(log: &[Record], agent: AgentId, epoch: u64, from_us: u64) -> Option<u64> {
    first_after(log, from_us, |r| r.state().is_some_and(|s| s.agent == agent && s.epoch >= epoch))
}

/// The first state of `agent` at or after `from_us` that no longer leads an epoch older than
/// `epoch`: it took `epoch` or a later one, follows, or holds or lands as a cut-off leader does.
#[must_use]
pub fn gave_up_lead(log: &[Record], agent: AgentId, epoch: u64, from_us: u64) -> Option<u64> {
    first_after(log, from_us, |r| {
        r.state().is_some_and(|s| {
            s.agent == agent && (s.epoch >= epoch || s.role != Role::Leader || s.mode != Mode::Flying)
        })
    })
}

/// From when on (at or after `from_us`) every state of `mission` in flight (`Flying` or
/// `Hold`; a landed agent is out of it) carries one and the same epoch, up to `to_us`: the
/// arrival just after the last state of another epoch (`from_us` when there was none). `None`
/// when there are no such states in the interval.
#[must_use]
pub fn one_epoch_from(log: &[Record], mission: u64, from_us: u64, to_us: u64) -> Option<u64> {
    let states: Vec<(u64, u64)> = log
        .iter()
        .filter(|r| r.t_us >= from_us && r.t_us < to_us)
        .filter_map(|r| {
            let s =
                r.state().filter(|s| s.mission == mission && matches!(s.mode, Mode::Flying | Mode::Hold))?;
            Some((r.t_us, s.epoch))
        })
        .collect();
    let last_epoch = states.last()?.1;
    Some(states.iter().rev().find(|(_, e)| *e != last_epoch).map_or(from_us, |(t, _)| t + 1))
}

/// When each of `agents` had joined (its `AgentJoined` event) at or after `from_us`: the latest.
#[must_use]
pub fn all_joined(log: &[Record], agents: &[AgentId], from_us: u64) -> Option<u64> {
    agents
        .iter()
        .map(|a| {
            first_after(log, from_us, |r| r.event().is_some_and(|e| e.kind == EventKind::AgentJoined(*a)))
        })
        .try_fold(0, |latest, t| t.map(|t| latest.max(t)))
}

/// Percentile `p` (0..=100) of `values` by nearest rank; `None` for none.
#[must_use]
pub fn percentile(values: &[f64], p: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss, clippy::cast_precision_loss)]
    let rank = ((p / 100.0 * v.len() as f64).ceil() as usize).clamp(1, v.len());
    Some(v[rank - 1])
}

#[cfg(test)]
#[path = "invariants_tests.rs"]
mod tests;
