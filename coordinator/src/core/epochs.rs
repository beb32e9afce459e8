//! New epochs of a running mission: re-election after a leader loss, reform on request, a lost
//! member's return, and the reshape they share (the rules are in the module docs of [`super`]).

use std::time::Instant;

use wire::{AgentId, ClockMode, EventKind, FormationSpec, Geometry, Lifecycle, MissionReply};

use super::{mission_time_s, Core};
use crate::plan::{geometries_for, reform, DT_S};
use crate::transition;

impl Core {
    pub(super) fn reelect(&mut self, now: Instant, old: AgentId) {
        let Some(m) = self.mission.as_ref() else { return };
        let remaining: Vec<AgentId> =
            m.followers.iter().copied().filter(|id| self.roster.contains_key(id)).collect();
        let Some(new) = remaining.iter().copied().min() else {
            return self.finish(now, Lifecycle::Aborted, "leader lost and no follower left");
        };
        let Some(plan) = &m.plan else {
            let why = "leader lost: an adopted mission's formation is unknown, it cannot be re-planned";
            return self.finish(now, Lifecycle::Aborted, why);
        };
        let others: Vec<AgentId> = remaining.into_iter().filter(|id| *id != new).collect();
        let geometries = match geometries_for(&plan.spec.formation, &plan.scenario, others.len()) {
            Ok(g) => g,
            Err(reason) => {
                let why = format!("cannot re-plan the formation: {reason}");
                return self.finish(now, Lifecycle::Aborted, &why);
            }
        };
        self.reshape(now, new, others, geometries);
        if let Some(m) = self.mission.as_mut() {
            m.leader_changes += 1;
        }
        self.assign_all();
        self.publish(now, EventKind::LeaderChanged { old: Some(old), new });
        self.advance(now);
    }

    /// A member that was lost (its liveliness went: a hung process, a cut link) and is back
    /// still flies the epoch it was lost in; a returning leader would go on leading it. It is
    /// readmitted as the last follower under a new epoch, so that one epoch is in force again,
    /// into the free slot ([`free_slot`]; the rule is in the module docs of [`super`]). Its
    /// slot is new to it or it is far from it (a leader was flying the reference), so this
    /// epoch flies without a transition. Realtime missions with a known formation only: a
    /// lockstep member's clock went on without it.
    pub(super) fn readmit(&mut self, now: Instant, agent: AgentId) {
        let Some(m) = self.mission.as_ref().filter(|m| m.clock() == ClockMode::Realtime) else { return };
        let Some(plan) = &m.plan else { return };
        let mut others = m.followers.clone();
        others.push(agent);
        let geometries = match geometries_for(&plan.spec.formation, &plan.scenario, others.len()) {
            Ok(g) => free_slot(&m.geometries, g),
            Err(reason) => {
                tracing::warn!(%agent, %reason, "a returning member cannot be readmitted");
                return;
            }
        };
        let leader = m.leader;
        tracing::info!(%agent, "a lost member is back: readmitted as a follower under a new epoch");
        self.reshape(now, leader, others, geometries);
        let Some(m) = self.mission.as_ref() else { return };
        let followers = m.followers.clone();
        self.assign_all();
        self.publish(now, EventKind::FormationChanged { leader, followers });
    }

    pub(super) fn reform(
        &mut self,
        now: Instant,
        mission: u64,
        formation: Option<&FormationSpec>,
        leader: Option<AgentId>,
    ) -> MissionReply {
        let Some(m) = self.mission.as_ref().filter(|m| m.id == mission) else {
            return MissionReply::Refused { reason: format!("unknown mission {mission}") };
        };
        if !m.is_active() {
            return MissionReply::Refused {
                reason: format!("mission {mission} is already {:?}", m.lifecycle),
            };
        }
        let asked = (formation.cloned(), leader);
        if let Some(done) = m.last_reform.as_ref().filter(|r| (r.formation.clone(), r.leader) == asked) {
            // A retry of the reform in force: its answer again, not one more epoch.
            if matches!(done.reply, MissionReply::Reformed { epoch, .. } if epoch == m.epoch) {
                return done.reply.clone();
            }
        }
        let Some(plan) = &m.plan else {
            let reason = format!(
                "mission {mission} was adopted after a coordinator restart without its members' \
                 assignments: its formation is unknown, it cannot be reformed (stop it and start a new one)"
            );
            return MissionReply::Refused { reason };
        };
        let roster = &self.roster;
        let current = (&plan.spec.formation, m.leader, m.followers.as_slice());
        let r = match reform(current, &plan.scenario, |id| roster.contains_key(&id), formation, leader) {
            Ok(r) => r,
            Err(reason) => {
                tracing::info!(%reason, "reform refused");
                return MissionReply::Refused { reason };
            }
        };
        let old = m.leader;
        self.reshape(now, r.leader, r.followers, r.geometries);
        let Some(m) = self.mission.as_mut() else { return MissionReply::Refused { reason: "gone".into() } };
        if let Some(plan) = m.plan.as_mut() {
            plan.spec.formation = r.formation;
        }
        if old != r.leader {
            m.leader_changes += 1;
        }
        let (epoch, followers) = (m.epoch, m.followers.clone());
        self.assign_all();
        if old != r.leader {
            self.publish(now, EventKind::LeaderChanged { old: Some(old), new: r.leader });
        }
        self.publish(now, EventKind::FormationChanged { leader: r.leader, followers });
        let reply = MissionReply::Reformed { mission, epoch, leader: r.leader };
        if let Some(m) = self.mission.as_mut() {
            let (formation, leader) = asked;
            m.last_reform = Some(crate::mission::AppliedReform { formation, leader, reply: reply.clone() });
        }
        reply
    }

    /// A new epoch with `leader` and the formation `geometries` for `others` (in the order of
    /// the rule, used as it is when transitions are off): with transitions, the members take
    /// the slots of least total squared travel and move there on one common profile.
    pub(super) fn reshape(
        &mut self,
        now: Instant,
        leader: AgentId,
        others: Vec<AgentId>,
        geometries: Vec<Geometry>,
    ) {
        let speed = self.config.transition_speed_mps;
        let Some(m) = self.mission.as_mut() else { return };
        let mut current = transition::slots(m.leader, &m.followers, &m.geometries);
        current.retain(|id, _| *id == leader || others.contains(id));
        let t = (speed > 0.0 && current.len() == others.len() + 1 && current.contains_key(&leader))
            .then(|| transition::plan(&current, leader, &geometries, speed));
        self.last_epoch += 1;
        m.epoch = self.last_epoch;
        m.leader = leader;
        m.followers = t.as_ref().map_or(others, |t| t.followers.clone());
        m.geometries = geometries;
        m.assigned_at = now;
        if let Some(t) = t.as_ref().filter(|t| t.duration_s > 0.0) {
            // Lockstep: agents take it at the first step after the acknowledged window.
            let start_s = match (m.clock(), m.tick) {
                (ClockMode::Lockstep, Some(k)) => (k + 1) as f64 * DT_S,
                _ => mission_time_s(m, now),
            };
            tracing::info!(
                epoch = m.epoch,
                duration_s = t.duration_s,
                planned_min_separation_m = t.min_separation_m,
                "formation transition"
            );
            m.separation.begin_transition(m.epoch, start_s, t.duration_s, t.min_separation_m);
        }
        m.transition = t;
    }
}

/// The followers' geometries after a readmission: the current ones (`held`, in follower order)
/// and, for the returning member, the slot of the formation laid out again (`full`, one more)
/// that no member holds; `full` itself when it does not contain every held slot.
pub(super) fn free_slot(held: &[Geometry], full: Vec<Geometry>) -> Vec<Geometry> {
    let mut free = full.clone();
    for g in held {
        match free.iter().position(|f| f == g) {
            Some(i) => {
                free.remove(i);
            }
            None => return full,
        }
    }
    match free.as_slice() {
        [slot] => held.iter().copied().chain([*slot]).collect(),
        _ => full,
    }
}
