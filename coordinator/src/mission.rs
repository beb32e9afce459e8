//! One mission as the coordinator runs it: lifecycle, epoch, current leader and followers,
//! the lockstep clock, the transition of the current epoch, and the formation metrics
//! accumulated from the agents' states. A mission adopted after a coordinator restart has the
//! plan its members' assignments make (`plan::from_assignments`); one whose members did not
//! tell them has none (members, epoch and clock from the agents' states): it can be reported,
//! stopped and completed, not re-planned.

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

use serde::Serialize;
use wire::{
    AgentId, AgentState, Assignment, ClockMode, FormationSpec, Geometry, Lifecycle, MissionReply,
    MissionSpec, Role,
};

use crate::plan::{MissionPlan, DT_S};
use crate::separation::Separation;
use crate::transition::Transition;

/// Leader state older than this makes a follower hold (WIRE.md).
pub const LEADER_TIMEOUT_MS: u32 = 500;
/// Control steps one lockstep tick covers by default (1 s of flight). The ack barrier is paid
/// once per window and costs about as much as 100 control steps of 64 agents on two cores, so
/// it sets lockstep speed with many agents: 64 agents at a 100 Hz exchange ran 7x real time
/// with 100-step windows and 27x with 1000 (BENCHMARKS.md). A window only bounds how far the
/// leader runs ahead; the flight is the same for any window.
pub const LOCKSTEP_WINDOW_STEPS: u64 = 1000;
/// Metrics skip the first seconds of the mission (MODEL.md section 8).
pub const TRANSIENT_S: f64 = sim::metrics::TRANSIENT_S;

#[derive(Debug, Clone)]
pub struct Mission {
    pub id: u64,
    /// `None` for a mission adopted without its members' assignments.
    pub plan: Option<MissionPlan>,
    pub clock: ClockMode,
    pub lifecycle: Lifecycle,
    pub epoch: u64,
    pub leader: AgentId,
    pub followers: Vec<AgentId>,
    pub geometries: Vec<Geometry>,
    pub created_at: Instant,
    /// When the current epoch's assignments were (re)sent.
    pub assigned_at: Instant,
    pub running_since: Option<Instant>,
    /// Lockstep: the tick in flight and who acknowledged it.
    pub tick: Option<u64>,
    pub acked: BTreeSet<AgentId>,
    pub tick_sent_at: Instant,
    /// Control steps per lockstep tick (>= 1).
    pub window_steps: u64,
    pub metrics: Metrics,
    pub separation: Separation,
    pub leader_changes: u32,
    /// The move into the current epoch's formation, when it has one.
    pub transition: Option<Transition>,
    /// The start request and its answer: a client's retry of it gets the same answer.
    pub started_by: Option<(MissionSpec, MissionReply)>,
    /// The last reform applied: a retry of it while its epoch is in force gets the same answer
    /// instead of one more epoch.
    pub last_reform: Option<AppliedReform>,
}

/// A reform as it was asked for, and its answer (which names the epoch it made).
#[derive(Debug, Clone, PartialEq)]
pub struct AppliedReform {
    pub formation: Option<FormationSpec>,
    pub leader: Option<AgentId>,
    pub reply: MissionReply,
}

impl Mission {
    pub fn new(id: u64, epoch: u64, plan: MissionPlan, now: Instant) -> Self {
        let mut m = Self::adopted(id, epoch, plan.spec.clock, plan.leader, plan.followers.clone(), now);
        m.geometries = plan.geometries.clone();
        m.plan = Some(plan);
        m
    }

    /// A mission found running after a coordinator restart, from its members' states.
    pub fn adopted(
        id: u64,
        epoch: u64,
        clock: ClockMode,
        leader: AgentId,
        followers: Vec<AgentId>,
        now: Instant,
    ) -> Self {
        Self {
            id,
            epoch,
            lifecycle: Lifecycle::Created,
            leader,
            followers,
            geometries: Vec::new(),
            plan: None,
            clock,
            created_at: now,
            assigned_at: now,
            running_since: None,
            tick: None,
            acked: BTreeSet::new(),
            tick_sent_at: now,
            window_steps: LOCKSTEP_WINDOW_STEPS,
            metrics: Metrics::default(),
            separation: Separation::default(),
            leader_changes: 0,
            transition: None,
            started_by: None,
            last_reform: None,
        }
    }

    /// The planned duration (bounded by the plan, so the conversion is exact; saturates
    /// rather than panics all the same); `None` for an adopted mission.
    pub fn duration(&self) -> Option<Duration> {
        let plan = self.plan.as_ref()?;
        Some(Duration::try_from_secs_f64(plan.duration_s).unwrap_or(Duration::MAX))
    }

    pub fn is_active(&self) -> bool {
        matches!(self.lifecycle, Lifecycle::Created | Lifecycle::Assigning | Lifecycle::Running)
    }

    pub fn clock(&self) -> ClockMode {
        self.clock
    }

    /// Leader first, then the followers in formation order.
    pub fn members(&self) -> Vec<AgentId> {
        std::iter::once(self.leader).chain(self.followers.iter().copied()).collect()
    }

    pub fn role_of(&self, agent: AgentId) -> Role {
        if agent == self.leader {
            Role::Leader
        } else if self.followers.contains(&agent) {
            Role::Follower
        } else {
            Role::Unassigned
        }
    }

    /// The current epoch's assignment for a member; `None` for an adopted mission.
    pub fn assignment(&self, agent: AgentId) -> Option<Assignment> {
        let plan = self.plan.as_ref()?;
        let role = self.role_of(agent);
        let index = self.followers.iter().position(|f| *f == agent);
        // The original start slot: only used by an agent on its first assignment of a mission.
        let start_slot = plan.followers.iter().position(|f| *f == agent).map_or(0, |i| i + 1);
        let start = if agent == plan.leader { 0 } else { start_slot };
        Some(Assignment {
            mission: self.id,
            epoch: self.epoch,
            agent,
            leader: self.leader,
            role,
            geometry: index.map(|i| self.geometries[i]),
            controller: plan.controller,
            scenario: plan.scenario.name.to_owned(),
            start_position_m: plan.starts[start],
            start_yaw_rad: 0.0,
            duration_s: plan.duration_s,
            dt_s: DT_S,
            clock: self.clock(),
            publish_every_steps: plan.spec.publish_every_steps,
            circumstance: plan.spec.circumstance.clone(),
            leader_timeout_ms: LEADER_TIMEOUT_MS,
            reference: plan.spec.reference.clone(),
            failsafe: plan.failsafe,
            transition: self.transition.as_ref().and_then(|t| t.wire_for(agent)),
        })
    }

    /// Lockstep: the tick after `current` ("compute every step up to s"): windows of
    /// `window_steps` steps, W-1, 2W-1, ... and finally the last step. Any window gives the
    /// same flight: a follower waits for exactly the leader sample each step needs, wherever
    /// the window ends.
    pub fn next_tick(&self, current: Option<u64>) -> Option<u64> {
        let last = self.plan.as_ref()?.steps().checked_sub(1)?;
        let w = self.window_steps.max(1);
        match current {
            None => Some((w - 1).min(last)),
            Some(s) if s >= last => None,
            Some(s) => Some((s + w).min(last)),
        }
    }

    /// Folds a state of this mission into the metrics; only members are tracked, so forged
    /// ids cannot grow the metrics beyond the mission's size.
    pub fn observe(&mut self, s: &AgentState) {
        if s.mission != self.id || !matches!(s.mode, wire::Mode::Flying | wire::Mode::Hold) {
            return;
        }
        let member = self.role_of(s.agent) != Role::Unassigned;
        if !self.metrics.agents.contains_key(&s.agent) && !member {
            return;
        }
        if member {
            self.separation.observe(s);
        }
        if s.time_s < TRANSIENT_S || s.mode != wire::Mode::Flying {
            return;
        }
        let error = match (s.role, &self.plan) {
            (Role::Follower, _) => s.formation_error_m,
            (Role::Leader, None) => None,
            (Role::Leader, Some(plan)) => {
                let r = plan.scenario.reference.sample(s.time_s).p;
                Some(
                    ((r[0] - s.state[0]).powi(2) + (r[1] - s.state[1]).powi(2) + (r[2] - s.state[2]).powi(2))
                        .sqrt(),
                )
            }
            (Role::Unassigned, _) => None,
        };
        if let Some(e) = error {
            self.metrics
                .agents
                .entry(s.agent)
                .or_insert_with(|| Track { role: s.role, ..Track::default() })
                .add(s.role, e);
        }
    }

    pub fn metrics_json(&self) -> String {
        let agents: Vec<AgentMetrics> = self.metrics.agents.iter().map(|(id, t)| t.summary(*id)).collect();
        // `None` (null) when no state of that role was flown after the transient, e.g. a mission
        // shorter than it: a 0 would read as a perfect formation.
        let worst = |role: Role| {
            agents
                .iter()
                .filter(|a| a.role == role.name() && a.samples > 0)
                .map(|a| a.rmse_after_m)
                .reduce(f64::max)
        };
        let report = Report {
            mission: self.id,
            scenario: self.plan.as_ref().map(|p| p.scenario.name),
            clock: if self.clock() == ClockMode::Lockstep { "lockstep" } else { "realtime" },
            duration_s: self.plan.as_ref().map(|p| p.duration_s),
            adopted: self.plan.is_none(),
            leader: self.leader.get(),
            leader_changes: self.leader_changes,
            leader_rmse_after_m: worst(Role::Leader),
            formation_rmse_after_m: worst(Role::Follower),
            min_separation_m: self.separation.min_m(),
            transitions: self.separation.transitions().to_vec(),
            agents,
        };
        serde_json::to_string(&report).unwrap_or_else(|e| format!("{{\"error\":{:?}}}", e.to_string()))
    }
}

/// Error statistics per agent after the transient (from the states they publish).
#[derive(Debug, Clone, Default)]
pub struct Metrics {
    pub agents: BTreeMap<AgentId, Track>,
}

#[derive(Debug, Clone)]
pub struct Track {
    role: Role,
    sum_sq: f64,
    peak: f64,
    samples: u64,
}

impl Default for Track {
    fn default() -> Self {
        Self { role: Role::Unassigned, sum_sq: 0.0, peak: 0.0, samples: 0 }
    }
}

impl Track {
    fn add(&mut self, role: Role, e: f64) {
        self.role = role;
        self.sum_sq += e * e;
        self.peak = self.peak.max(e);
        self.samples += 1;
    }

    fn summary(&self, id: AgentId) -> AgentMetrics {
        let rmse = if self.samples == 0 { 0.0 } else { (self.sum_sq / self.samples as f64).sqrt() };
        AgentMetrics {
            agent: id.get(),
            role: self.role.name(),
            rmse_after_m: rmse,
            peak_after_m: self.peak,
            samples: self.samples,
        }
    }
}

/// `metrics_json` of the Completed event: the leader's tracking error and each follower's
/// formation error, RMS and peak after the transient, from the published samples.
#[derive(Debug, Serialize)]
struct Report {
    mission: u64,
    /// `None` (with `duration_s`) for a mission adopted after a coordinator restart.
    scenario: Option<&'static str>,
    clock: &'static str,
    duration_s: Option<f64>,
    adopted: bool,
    leader: u32,
    leader_changes: u32,
    leader_rmse_after_m: Option<f64>,
    formation_rmse_after_m: Option<f64>,
    /// Smallest distance between two members flown (m, states of the same step compared).
    min_separation_m: Option<f64>,
    /// Each formation transition (reform, re-election) with its planned and flown minimum
    /// separation.
    transitions: Vec<crate::separation::TransitionReport>,
    agents: Vec<AgentMetrics>,
}

#[derive(Debug, Serialize)]
struct AgentMetrics {
    agent: u32,
    role: &'static str,
    rmse_after_m: f64,
    peak_after_m: f64,
    samples: u64,
}
