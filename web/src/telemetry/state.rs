//! [`TelemetryState`]: the latest state of every agent, every mission's lifecycle, live
//! metrics and decimated history. Plain data, no async: the telemetry task owns the only
//! instance and feeds it inputs; tests drive it directly.

use std::collections::BTreeMap;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use wire::{AgentId, AgentState, Event, EventKind, Lifecycle, Role};

use super::frame::{
    lifecycle_name, mode_name, parse_metrics, role_name, AgentFrame, Batch, EventFrame, Frame,
};
use super::link::SeqLoss;
use crate::api::body::{HealthView, LiveMetrics, MissionAgent, RosterAgent};

/// Mission time between two history samples of one agent (s): 20 Hz is plenty for figures.
pub const HISTORY_PERIOD_S: f64 = 0.05;
/// History samples kept per agent; beyond it the history is thinned to every second sample.
pub const HISTORY_CAP: usize = 20_000;
/// History samples of one mission, all agents together (about 6 MB): with many agents each
/// keeps `MISSION_HISTORY_SAMPLES / agents` (at least [`MIN_AGENT_HISTORY`]) before thinning.
pub const MISSION_HISTORY_SAMPLES: usize = 125_000;
pub const MIN_AGENT_HISTORY: usize = 256;
/// Agents recorded in one mission's history: a leader and `MAX_FOLLOWERS` followers.
pub const MAX_HISTORY_AGENTS: usize = wire::bounds::MAX_FOLLOWERS as usize + 1;
/// Missions tracked at once. Beyond it one is forgotten: first those the coordinator never
/// announced (states alone, e.g. forged ids) or that are over, oldest id first; else the oldest.
pub const MAX_MISSIONS: usize = 16;
/// Agents kept at once (`wire::bounds::MAX_AGENTS`): beyond it the absent agent heard from
/// longest ago is forgotten; if every agent is present, the newcomer is dropped (counted).
pub const MAX_AGENTS: usize = wire::bounds::MAX_AGENTS;

/// One history sample of one agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistSample {
    pub t_s: f64,
    pub p_m: [f64; 3],
    pub formation_error_m: Option<f64>,
    pub leader_distance_m: Option<f64>,
}

/// One agent's recorded path.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentHistory {
    pub role: Role,
    pub samples: Vec<HistSample>,
    period_s: f64,
}

/// A mission as the telemetry has seen it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MissionTrack {
    pub lifecycle: Option<Lifecycle>,
    pub epoch: u64,
    pub leader: Option<AgentId>,
    pub final_metrics: Option<serde_json::Value>,
    pub history: BTreeMap<AgentId, AgentHistory>,
    err_sq_sum: f64,
    err_count: u64,
    err_max: Option<f64>,
    samples: u64,
    time_s: f64,
    dirty: bool,
    pending_events: Vec<EventFrame>,
}

impl MissionTrack {
    #[must_use]
    pub fn live(&self) -> LiveMetrics {
        LiveMetrics {
            formation_error_rms_m: (self.err_count > 0)
                .then(|| (self.err_sq_sum / self.err_count as f64).sqrt()),
            formation_error_max_m: self.err_max,
            samples: self.samples,
            time_s: self.time_s,
        }
    }

    /// Whether the mission is over (completed or aborted).
    #[must_use]
    pub fn finished(&self) -> bool {
        matches!(self.lifecycle, Some(Lifecycle::Completed | Lifecycle::Aborted))
            || self.final_metrics.is_some()
    }
}

#[derive(Debug, Clone, Default)]
struct AgentEntry {
    present: bool,
    latest: Option<AgentState>,
    received: Option<Instant>,
    leader_distance_m: Option<f64>,
    /// Loss from the gaps in the agent's `seq`.
    link: SeqLoss,
}

/// Everything the telemetry task knows.
#[derive(Debug)]
pub struct TelemetryState {
    agents: BTreeMap<AgentId, AgentEntry>,
    missions: BTreeMap<u64, MissionTrack>,
    pending_events: Vec<EventFrame>,
    /// Arrival of the oldest sample not yet in a frame.
    oldest_pending: Option<Instant>,
    dirty: bool,
    seq: u64,
    /// A monotonic instant and the wall clock at that instant, to stamp frames.
    origin: (Instant, f64),
    /// Inputs dropped because the agent table was full of present agents.
    dropped_agents: u64,
}

impl Default for TelemetryState {
    fn default() -> Self {
        Self::new()
    }
}

fn unix_ms_now() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64() * 1e3)
}

fn xyz(s: &[f64; 12], i: usize) -> [f64; 3] {
    [s[i], s[i + 1], s[i + 2]]
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn ms(d: Duration) -> u64 {
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX)
}

impl TelemetryState {
    #[must_use]
    pub fn new() -> Self {
        Self {
            agents: BTreeMap::new(),
            missions: BTreeMap::new(),
            pending_events: Vec::new(),
            oldest_pending: None,
            dirty: false,
            seq: 0,
            origin: (Instant::now(), unix_ms_now()),
            dropped_agents: 0,
        }
    }

    fn unix_ms(&self, at: Instant) -> f64 {
        let (i0, u0) = self.origin;
        if at >= i0 {
            u0 + at.duration_since(i0).as_secs_f64() * 1e3
        } else {
            u0 - i0.duration_since(at).as_secs_f64() * 1e3
        }
    }

    fn leader_position(&self, mission: u64) -> Option<[f64; 3]> {
        let leader = self.missions.get(&mission).and_then(|m| m.leader);
        self.agents
            .iter()
            .filter_map(|(id, e)| e.latest.as_ref().map(|s| (id, s)))
            .find(|(id, s)| {
                s.mission == mission && (Some(**id) == leader || (leader.is_none() && s.role == Role::Leader))
            })
            .map(|(_, s)| xyz(&s.state, 0))
    }

    /// The track of `mission`, made room for under [`MAX_MISSIONS`].
    fn track(&mut self, mission: u64) -> &mut MissionTrack {
        if !self.missions.contains_key(&mission) && self.missions.len() >= MAX_MISSIONS {
            let expendable = |m: &MissionTrack| m.lifecycle.is_none() || m.finished();
            let victim = self
                .missions
                .iter()
                .find(|(_, m)| expendable(m))
                .or_else(|| self.missions.iter().next())
                .map(|(id, _)| *id);
            if let Some(id) = victim {
                self.missions.remove(&id);
            }
        }
        self.missions.entry(mission).or_default()
    }

    /// Whether `agent` has (or now got) a slot under [`MAX_AGENTS`].
    fn admit(&mut self, agent: AgentId) -> bool {
        if self.agents.contains_key(&agent) || self.agents.len() < MAX_AGENTS {
            return true;
        }
        let victim =
            self.agents.iter().filter(|(_, e)| !e.present).min_by_key(|(_, e)| e.received).map(|(id, _)| *id);
        match victim {
            Some(id) => {
                self.agents.remove(&id);
                true
            }
            None => {
                self.dropped_agents += 1;
                false
            }
        }
    }

    /// Entries held: agents, missions, history samples of every mission (memory bounds), and
    /// inputs dropped because the agent table was full.
    #[must_use]
    pub fn sizes(&self) -> (usize, usize, usize, u64) {
        let samples = self.missions.values().flat_map(|m| m.history.values()).map(|h| h.samples.len()).sum();
        (self.agents.len(), self.missions.len(), samples, self.dropped_agents)
    }

    /// A new state sample, received at `at`.
    pub fn on_state(&mut self, state: AgentState, at: Instant) {
        if !self.admit(state.agent) {
            return;
        }
        let mission = state.mission;
        let p = xyz(&state.state, 0);
        let track = self.track(mission);
        if state.role == Role::Leader && track.leader.is_none() {
            track.leader = Some(state.agent);
        }
        track.epoch = track.epoch.max(state.epoch);
        let is_leader = track.leader == Some(state.agent);
        let leader_distance_m =
            if is_leader { None } else { self.leader_position(mission).map(|l| dist(l, p)) };
        let track = self.track(mission);
        track.samples += 1;
        track.time_s = track.time_s.max(state.time_s);
        if let Some(e) = state.formation_error_m.filter(|e| e.is_finite()) {
            track.err_sq_sum += e * e;
            track.err_count += 1;
            track.err_max = Some(track.err_max.map_or(e, |m| m.max(e)));
        }
        let agents = track.history.len();
        if agents >= MAX_HISTORY_AGENTS && !track.history.contains_key(&state.agent) {
            track.dirty = true;
            self.store_latest(state, at, leader_distance_m);
            return;
        }
        let cap = (MISSION_HISTORY_SAMPLES / agents.max(1)).clamp(MIN_AGENT_HISTORY, HISTORY_CAP);
        let h = track.history.entry(state.agent).or_insert_with(|| AgentHistory {
            role: state.role,
            samples: Vec::new(),
            period_s: HISTORY_PERIOD_S,
        });
        h.role = state.role;
        let due = match h.samples.last() {
            None => true,
            Some(last) => state.time_s - last.t_s >= h.period_s || state.time_s < last.t_s,
        };
        if due {
            h.samples.push(HistSample {
                t_s: state.time_s,
                p_m: p,
                formation_error_m: state.formation_error_m,
                leader_distance_m,
            });
            while h.samples.len() >= cap {
                let thinned = h.samples.iter().step_by(2).copied().collect();
                h.samples = thinned;
                h.period_s *= 2.0;
            }
        }
        track.dirty = true;
        self.store_latest(state, at, leader_distance_m);
    }

    fn store_latest(&mut self, state: AgentState, at: Instant, leader_distance_m: Option<f64>) {
        let entry = self.agents.entry(state.agent).or_default();
        entry.link.on_seq(state.seq);
        entry.latest = Some(state);
        entry.received = Some(at);
        entry.leader_distance_m = leader_distance_m;
        self.dirty = true;
        self.oldest_pending = Some(self.oldest_pending.map_or(at, |o| o.min(at)));
    }

    pub fn on_event(&mut self, event: &Event) {
        let frame = EventFrame::from_wire(event);
        // Roster changes outside any mission (mission 0) are news, not a mission.
        if event.mission == 0 && matches!(event.kind, EventKind::AgentJoined(_) | EventKind::AgentLost(_)) {
            self.pending_events.push(frame);
            self.dirty = true;
            return;
        }
        let track = self.track(event.mission);
        track.epoch = track.epoch.max(event.epoch);
        match &event.kind {
            EventKind::MissionState(l) => track.lifecycle = Some(*l),
            EventKind::LeaderChanged { new, .. } | EventKind::FormationChanged { leader: new, .. } => {
                track.leader = Some(*new)
            }
            EventKind::Completed { metrics_json } => {
                track.final_metrics = Some(parse_metrics(metrics_json));
                if !matches!(track.lifecycle, Some(Lifecycle::Aborted)) {
                    track.lifecycle = Some(Lifecycle::Completed);
                }
            }
            EventKind::AgentJoined(_)
            | EventKind::AgentLost(_)
            | EventKind::Hold(_)
            | EventKind::Resumed(_)
            | EventKind::GeofenceBreach { .. }
            | EventKind::SeparationViolation { .. }
            | EventKind::Landing { .. }
            | EventKind::Landed(_) => {}
        }
        track.pending_events.push(frame.clone());
        track.dirty = true;
        self.pending_events.push(frame);
        self.dirty = true;
    }

    pub fn on_presence(&mut self, agent: AgentId, present: bool) {
        if !self.admit(agent) {
            return;
        }
        self.agents.entry(agent).or_default().present = present;
        self.dirty = true;
    }

    fn agent_frame(&self, id: AgentId, e: &AgentEntry, now: Instant) -> Option<AgentFrame> {
        let s = e.latest.as_ref()?;
        Some(AgentFrame {
            id: id.0,
            mission: s.mission,
            present: e.present,
            role: role_name(s.role),
            mode: mode_name(s.mode),
            epoch: s.epoch,
            step: s.step,
            time_s: s.time_s,
            p_m: xyz(&s.state, 0),
            v_mps: xyz(&s.state, 3),
            att_rad: xyz(&s.state, 6),
            thrust_n: s.thrust_n,
            formation_error_m: s.formation_error_m,
            leader_distance_m: e.leader_distance_m,
            health: HealthView {
                decode_errors: s.health.decode_errors,
                missed_deadlines: s.health.missed_deadlines,
                leader_age_ms: s.health.leader_age_ms,
            },
            link: e.link.view(),
            age_ms: e.received.map_or(0, |r| ms(now.saturating_duration_since(r))),
        })
    }

    /// The batch of frames since the last one, if anything changed.
    pub fn build(&mut self, now: Instant) -> Option<Batch> {
        if !self.dirty {
            return None;
        }
        self.seq += 1;
        let built_unix_ms = self.unix_ms(now);
        let oldest_sample_unix_ms = self.oldest_pending.map(|o| self.unix_ms(o));
        let agents: Vec<AgentFrame> =
            self.agents.iter().filter_map(|(id, e)| self.agent_frame(*id, e, now)).collect();
        let mut missions = Vec::new();
        for (id, track) in &mut self.missions {
            if !track.dirty {
                continue;
            }
            track.dirty = false;
            missions.push(Frame {
                seq: self.seq,
                mission: Some(*id),
                built_unix_ms,
                oldest_sample_unix_ms,
                agents: agents.iter().filter(|a| a.mission == *id).cloned().collect(),
                events: std::mem::take(&mut track.pending_events),
            });
        }
        let all = Frame {
            seq: self.seq,
            mission: None,
            built_unix_ms,
            oldest_sample_unix_ms,
            agents,
            events: std::mem::take(&mut self.pending_events),
        };
        self.dirty = false;
        self.oldest_pending = None;
        Some(Batch { all, missions })
    }

    /// Every agent seen (by presence or state).
    #[must_use]
    pub fn roster(&self, now: Instant) -> Vec<RosterAgent> {
        self.agents
            .iter()
            .map(|(id, e)| {
                let s = e.latest.as_ref();
                RosterAgent {
                    id: id.0,
                    present: e.present,
                    mission: s.map(|s| s.mission),
                    role: s.map(|s| role_name(s.role).to_string()),
                    mode: s.map(|s| mode_name(s.mode).to_string()),
                    health: s.map(|s| HealthView {
                        decode_errors: s.health.decode_errors,
                        missed_deadlines: s.health.missed_deadlines,
                        leader_age_ms: s.health.leader_age_ms,
                    }),
                    last_seen_ms: e.received.map(|r| ms(now.saturating_duration_since(r))),
                }
            })
            .collect()
    }

    /// Ids of agents that are present or have published.
    #[must_use]
    pub fn known_agents(&self) -> Vec<AgentId> {
        self.agents.keys().copied().collect()
    }

    #[must_use]
    pub fn mission(&self, id: u64) -> Option<&MissionTrack> {
        self.missions.get(&id)
    }

    #[must_use]
    pub fn mission_ids(&self) -> Vec<u64> {
        self.missions.keys().copied().collect()
    }

    /// The agents whose latest state belongs to `mission`.
    #[must_use]
    pub fn mission_agents(&self, mission: u64, now: Instant) -> Vec<MissionAgent> {
        self.agents
            .iter()
            .filter_map(|(id, e)| {
                let s = e.latest.as_ref().filter(|s| s.mission == mission)?;
                Some(MissionAgent {
                    id: id.0,
                    role: role_name(s.role).into(),
                    mode: mode_name(s.mode).into(),
                    formation_error_m: s.formation_error_m,
                    leader_distance_m: e.leader_distance_m,
                    last_seen_ms: e.received.map_or(0, |r| ms(now.saturating_duration_since(r))),
                })
            })
            .collect()
    }

    /// Lifecycle name of a mission, if known.
    #[must_use]
    pub fn lifecycle(&self, id: u64) -> Option<&'static str> {
        self.missions.get(&id).and_then(|m| m.lifecycle).map(lifecycle_name)
    }
}

#[cfg(test)]
mod tests;
