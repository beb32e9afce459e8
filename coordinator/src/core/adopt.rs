//! Adopting a running mission after a coordinator restart (the module docs of [`super`]):
//! the states of a mission this coordinator does not know are collected for [`ADOPT_SETTLE`],
//! then every member is asked for the assignment it flies ([`Action::Ask`]); with all of them
//! the mission is taken over with its plan (`plan::from_assignments`: clock, length, gains,
//! formation), so that it can be reformed, re-elected and, in lockstep, ticked on from the step
//! its members stand at. Without them after [`ADOPT_ASK_TIMEOUT`] it is taken over as reported
//! (realtime, no plan: status, stop and completion only).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use wire::{AgentId, AgentState, Assignment, ClockMode, ClockTick, EventKind, Lifecycle, Mode, Role};

use super::{Action, Core, ADOPT_ASK_TIMEOUT, ADOPT_GIVE_UP, ADOPT_SETTLE, STARTUP};
use crate::mission::Mission;
use crate::plan::from_assignments;

/// A running mission this coordinator does not know, being learnt from its members' states.
#[derive(Debug)]
pub(super) struct Adopting {
    mission: u64,
    epoch: u64,
    since: Instant,
    roles: BTreeMap<AgentId, Role>,
    time_s: f64,
    /// The newest step a member reported (lockstep: where the clock stands).
    step: u64,
    /// When the members were asked for their assignments.
    asked: Option<Instant>,
    assignments: BTreeMap<AgentId, Assignment>,
}

impl Core {
    /// Start requests wait while a running mission may still be unseen or is being adopted.
    pub(super) fn learning(&self, now: Instant) -> bool {
        now.saturating_duration_since(self.started_at) < STARTUP || self.adopting.is_some()
    }

    /// A state of a mission this coordinator does not run: a running mission of a previous
    /// coordinator is collected for adoption.
    pub(super) fn learn(&mut self, now: Instant, s: &AgentState) {
        let unknown = s.mission > self.last_mission && !self.mission.as_ref().is_some_and(Mission::is_active);
        // A mission number from the future is forged (or a day-wrong clock): adopting it would
        // refuse every real start after it (`wire::bounds::mission_number`).
        let plausible = wire::bounds::mission_number("mission", s.mission, self.unix_ms(now)).is_ok();
        if !unknown
            || !plausible
            || !matches!(s.mode, Mode::Flying | Mode::Hold)
            || s.role == Role::Unassigned
            || !self.roster.contains_key(&s.agent)
        {
            return;
        }
        let fresh = || Adopting {
            mission: s.mission,
            epoch: s.epoch,
            since: now,
            roles: BTreeMap::new(),
            time_s: s.time_s,
            step: s.step,
            asked: None,
            assignments: BTreeMap::new(),
        };
        let a = self.adopting.get_or_insert_with(fresh);
        if (s.mission, s.epoch) > (a.mission, a.epoch) {
            *a = fresh();
        } else if (s.mission, s.epoch) < (a.mission, a.epoch) {
            return;
        }
        let new_member = a.roles.insert(s.agent, s.role).is_none();
        a.time_s = a.time_s.max(s.time_s);
        a.step = a.step.max(s.step);
        if new_member && a.asked.is_some() {
            self.actions.push_back(Action::Ask(s.agent));
        }
        self.maybe_adopt(now);
    }

    /// A member's answer to [`Action::Ask`] (bound-checked where it entered).
    pub fn handle_current(&mut self, now: Instant, assignment: Assignment) {
        let Some(a) = self.adopting.as_mut() else { return };
        let member = a.roles.get(&assignment.agent) == Some(&assignment.role);
        if (assignment.mission, assignment.epoch) != (a.mission, a.epoch) || !member {
            return;
        }
        a.assignments.insert(assignment.agent, assignment);
        self.maybe_adopt(now);
    }

    pub(super) fn maybe_adopt(&mut self, now: Instant) {
        let Some(a) = self.adopting.as_mut() else { return };
        let (mission, waited) = (a.mission, now.saturating_duration_since(a.since));
        let leader = a.roles.iter().find(|(_, r)| **r == Role::Leader).map(|(id, _)| *id);
        let Some(leader) = leader.filter(|_| waited >= ADOPT_SETTLE) else {
            if waited >= ADOPT_GIVE_UP {
                tracing::warn!(mission, "not adopting a running mission whose leader is silent");
                self.last_mission = self.last_mission.max(mission);
                self.adopting = None;
            }
            return;
        };
        let Some(asked) = a.asked else {
            a.asked = Some(now);
            let members: Vec<AgentId> = a.roles.keys().copied().collect();
            self.actions.extend(members.into_iter().map(Action::Ask));
            return;
        };
        let answered = a.roles.keys().all(|id| a.assignments.contains_key(id));
        if !answered && now.saturating_duration_since(asked) < ADOPT_ASK_TIMEOUT {
            return;
        }
        let Some(a) = self.adopting.take() else { return };
        let followers: Vec<AgentId> =
            a.roles.iter().filter(|(_, r)| **r == Role::Follower).map(|(id, _)| *id).collect();
        let planned = a.assignments.get(&leader).filter(|_| answered).map(|l| {
            let others: Vec<Assignment> =
                a.assignments.values().filter(|f| f.agent != leader).cloned().collect();
            from_assignments(l, &others)
        });
        let mut m = match planned {
            Some(Ok(plan)) => {
                let mut m = Mission::new(a.mission, a.epoch, plan, now);
                m.window_steps = self.config.window_steps;
                m
            }
            Some(Err(reason)) => {
                tracing::warn!(%reason, "the members' assignments do not make one mission: adopted without a plan");
                Mission::adopted(a.mission, a.epoch, ClockMode::Realtime, leader, followers, now)
            }
            None => {
                tracing::warn!(mission, "not every member told its assignment: adopted without a plan");
                Mission::adopted(a.mission, a.epoch, ClockMode::Realtime, leader, followers, now)
            }
        };
        m.lifecycle = Lifecycle::Running;
        m.running_since = now.checked_sub(Duration::from_secs_f64(a.time_s.max(0.0)));
        let planned = m.plan.is_some();
        tracing::info!(mission = m.id, epoch = m.epoch, %leader, followers = ?m.followers, planned, "adopted a running mission");
        self.last_mission = self.last_mission.max(m.id);
        self.last_epoch = self.last_epoch.max(m.epoch);
        let lockstep = m.clock() == ClockMode::Lockstep;
        self.mission = Some(m);
        self.publish(now, EventKind::MissionState(Lifecycle::Running));
        if lockstep {
            self.resume_clock(now, a.step);
        }
    }

    /// Lockstep: the clock goes on from `step`, the newest step a member reported. That tick
    /// costs the members that are there nothing but an ack, and brings any that are behind to
    /// it; the windows after it are the usual ones (any window flies the same).
    fn resume_clock(&mut self, now: Instant, step: u64) {
        let Some(m) = self.mission.as_mut() else { return };
        m.tick = Some(step);
        m.acked.clear();
        m.tick_sent_at = now;
        let tick = ClockTick { mission: m.id, epoch: m.epoch, step };
        tracing::info!(step, "lockstep clock resumed");
        self.actions.push_back(Action::Tick(tick));
    }
}
