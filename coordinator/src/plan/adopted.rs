//! The plan of a mission a restarted coordinator takes over, rebuilt from the assignments its
//! members fly (each answers `wire::keys::Key::Current`). What an assignment does not carry is
//! chosen so that the mission flies on unchanged and can be re-planned:
//!
//! - the formation is the explicit list of the followers' current geometries, in ascending id
//!   order (the planner's own order); a reform without a new formation keeps it, a leader loss
//!   keeps its first N entries (`geometries_for`);
//! - the controller is the assignment's, with its final gains (no design parameters);
//! - the starts are the members' own start positions (only a first assignment uses them).
//!
//! Every member must fly the same mission, epoch, leader, clock, scenario, length, step,
//! exchange period and gains: assignments that disagree are not one mission and are refused.

use wire::{Assignment, ControllerSpec, FormationSpec, MissionSpec, Role};

use super::{scenario, MissionPlan, DT_S};

/// The plan of the running mission that `leader` and `followers` (any order) fly.
pub fn from_assignments(leader: &Assignment, followers: &[Assignment]) -> Result<MissionPlan, String> {
    if leader.role != Role::Leader || leader.leader != leader.agent {
        return Err(format!("agent {} does not lead the mission it reports", leader.agent));
    }
    let mut followers: Vec<&Assignment> = followers.iter().collect();
    followers.sort_by_key(|a| a.agent);
    let same = |a: &Assignment| {
        a.mission == leader.mission
            && a.epoch == leader.epoch
            && a.leader == leader.agent
            && a.role == Role::Follower
            && a.clock == leader.clock
            && a.scenario == leader.scenario
            && a.reference == leader.reference
            && a.duration_s == leader.duration_s
            && a.dt_s == leader.dt_s
            && a.publish_every_steps == leader.publish_every_steps
            && a.circumstance == leader.circumstance
            && a.controller == leader.controller
    };
    if let Some(odd) = followers.iter().find(|a| !same(a)) {
        return Err(format!("agent {} flies another mission than its leader {}", odd.agent, leader.agent));
    }
    if leader.dt_s != DT_S {
        return Err(format!("the mission steps {} s, this coordinator {DT_S} s", leader.dt_s));
    }
    let geometries: Vec<wire::Geometry> = followers.iter().filter_map(|a| a.geometry).collect();
    if geometries.len() != followers.len() {
        return Err("a follower's assignment has no geometry".into());
    }
    let controller = match leader.controller {
        ControllerSpec::Hinf { .. } => "hinf",
        ControllerSpec::Ibs { .. } => "ibs",
        ControllerSpec::HinfI { .. } => "hinf-i",
    };
    let spec = MissionSpec {
        scenario: leader.scenario.clone(),
        controller: controller.to_owned(),
        gamma: None,
        formation: FormationSpec::Explicit(geometries.clone()),
        followers: u32::try_from(followers.len()).map_err(|e| e.to_string())?,
        leader: Some(leader.agent),
        clock: leader.clock,
        duration_s: Some(leader.duration_s),
        circumstance: leader.circumstance.clone(),
        publish_every_steps: leader.publish_every_steps,
        reference: leader.reference.clone(),
        weights: None,
        hinf_gains: None,
        ibs_gains: None,
        failsafe: Some(leader.failsafe),
        observer_rad_s: None,
    };
    let scenario = scenario(&spec)?;
    let starts =
        std::iter::once(leader).chain(followers.iter().copied()).map(|a| a.start_position_m).collect();
    Ok(MissionPlan {
        spec,
        scenario,
        controller: leader.controller,
        duration_s: leader.duration_s,
        leader: leader.agent,
        followers: followers.iter().map(|a| a.agent).collect(),
        geometries,
        starts,
        failsafe: leader.failsafe,
    })
}
