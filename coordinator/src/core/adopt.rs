//! Adopting a running mission after a coordinator restart (the module docs of [`super`]):
//! the states of a mission this coordinator does not know are collected for [`ADOPT_SETTLE`],
//! then the mission is taken over as its members report it.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use wire::{AgentId, AgentState, ClockMode, EventKind, Lifecycle, Mode, Role};

use super::{Core, ADOPT_GIVE_UP, ADOPT_SETTLE, STARTUP};
use crate::mission::Mission;

/// A running mission this coordinator does not know, being learnt from its members' states.
#[derive(Debug)]
pub(super) struct Adopting {
    mission: u64,
    epoch: u64,
    since: Instant,
    roles: BTreeMap<AgentId, Role>,
    time_s: f64,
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
        if !unknown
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
        };
        let a = self.adopting.get_or_insert_with(fresh);
        if (s.mission, s.epoch) > (a.mission, a.epoch) {
            *a = fresh();
        } else if (s.mission, s.epoch) < (a.mission, a.epoch) {
            return;
        }
        a.roles.insert(s.agent, s.role);
        a.time_s = a.time_s.max(s.time_s);
        self.maybe_adopt(now);
    }

    pub(super) fn maybe_adopt(&mut self, now: Instant) {
        let Some(a) = &self.adopting else { return };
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
        let Some(a) = self.adopting.take() else { return };
        let followers: Vec<AgentId> =
            a.roles.iter().filter(|(_, r)| **r == Role::Follower).map(|(id, _)| *id).collect();
        let mut m = Mission::adopted(a.mission, a.epoch, ClockMode::Realtime, leader, followers, now);
        m.lifecycle = Lifecycle::Running;
        m.running_since = now.checked_sub(Duration::from_secs_f64(a.time_s.max(0.0)));
        tracing::info!(mission = m.id, epoch = m.epoch, %leader, followers = ?m.followers, "adopted a running mission");
        self.last_mission = self.last_mission.max(m.id);
        self.last_epoch = self.last_epoch.max(m.epoch);
        self.mission = Some(m);
        self.publish(now, EventKind::MissionState(Lifecycle::Running));
    }
}
