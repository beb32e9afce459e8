//! Mission validation and formation planning: a [`MissionSpec`] from a client becomes a
//! [`MissionPlan`] or a refusal that says what is wrong, before any agent moves.
//!
//! - Leader: the requested one (must be live), else the lowest live `AgentId`.
//! - Followers: the lowest live ids after the leader, in ascending order; follower `i` gets
//!   geometry `i` of the formation.
//! - Formation: shape `scenario` is the scenario's own geometry for N followers
//!   (`Scenario::followers`: the offline runner's geometries and start positions); `line`, `v`,
//!   `column`, `ring` are `control::formation::shape`; `Explicit` is one geometry per follower.
//!   Shape and explicit followers start on their spot relative to the leader's start, at the
//!   scenario's follower start height.
//! - Re-planning after a leader change ([`geometries_for`]): the same formation for one
//!   follower less (an explicit list keeps its first N entries).

use control::formation::{check_separation, shape, spread};
use control::{HinfDesign, IbsGains};
use nalgebra::Vector3;
use plant::VehicleParams;
use sim::{Circumstance, ControllerKind, Scenario};
use wire::{AgentId, ControllerSpec, FormationSpec, Geometry, MissionSpec};

pub use control::formation::MIN_SEPARATION_M;
/// Control and integration step of every mission (SPEC section 2).
pub const DT_S: f64 = 1e-3;
/// Shape name that selects the scenario's own geometry.
pub const SCENARIO_SHAPE: &str = "scenario";

/// A validated mission, ready to assign.
#[derive(Debug, Clone)]
pub struct MissionPlan {
    pub spec: MissionSpec,
    pub scenario: Scenario,
    pub controller: ControllerSpec,
    pub duration_s: f64,
    pub leader: AgentId,
    /// In formation order.
    pub followers: Vec<AgentId>,
    pub geometries: Vec<Geometry>,
    /// Start positions, leader first then followers in order.
    pub starts: Vec<[f64; 3]>,
}

impl MissionPlan {
    pub fn steps(&self) -> u64 {
        (self.duration_s / DT_S).round() as u64
    }
}

fn to_wire(g: &control::Geometry) -> Geometry {
    Geometry { d_m: g.d_m, rho_rad: g.rho_rad, sigma_rad: g.sigma_rad }
}

fn to_control(g: &Geometry) -> control::Geometry {
    control::Geometry { d_m: g.d_m, rho_rad: g.rho_rad, sigma_rad: g.sigma_rad }
}

/// The controller and its final gains: H-infinity designed by Theorem 2 for `gamma` (default
/// design otherwise) and checked; IBS with the default gains and the designed attitude gains
/// (the offline runner's choice).
pub fn controller(kind: &str, gamma: Option<f64>) -> Result<ControllerSpec, String> {
    let kind: ControllerKind = kind.parse()?;
    let j = VehicleParams::TABLE_I.inertia_kg_m2;
    let design = HinfDesign { gamma: gamma.unwrap_or(HinfDesign::default().gamma), ..HinfDesign::default() };
    let g = design.design(&j).map_err(|e| format!("gains fail Theorem 2: {e}"))?;
    design.check(&g, &j).map_err(|e| format!("gains fail Theorem 2: {e}"))?;
    Ok(match kind {
        ControllerKind::Hinf => ControllerSpec::Hinf { k_p: g.k_p.into(), k_v: g.k_v.into(), k_zeta: g.k_zeta.into(), k_eta: g.k_eta.into() },
        ControllerKind::Ibs => {
            let ibs = IbsGains::default();
            ibs.validate().map_err(|e| format!("IBS gains: {e}"))?;
            ControllerSpec::Ibs { b: ibs.b.into(), c: ibs.c.into(), k: ibs.k.into(), k_zeta: g.k_zeta.into(), k_eta: g.k_eta.into() }
        }
    })
}

/// The formation's geometries for `n` followers.
pub fn geometries_for(formation: &FormationSpec, scenario: &Scenario, n: usize) -> Result<Vec<Geometry>, String> {
    let geometries = match formation {
        FormationSpec::Shape { name, .. } if name == SCENARIO_SHAPE => spread(&scenario.geometry, n),
        FormationSpec::Shape { name, spacing_m } => shape(name, n, *spacing_m).map_err(|e| e.to_string())?,
        FormationSpec::Explicit(list) if list.len() < n => {
            return Err(format!("the formation lists {} geometries for {n} followers", list.len()));
        }
        FormationSpec::Explicit(list) => list.iter().take(n).map(to_control).collect(),
    };
    check_separation(&geometries, MIN_SEPARATION_M).map_err(|e| format!("formation refused: {e}"))?;
    Ok(geometries.iter().map(to_wire).collect())
}

/// Geometries and start positions of the mission's followers.
fn formation(spec: &MissionSpec, scenario: &Scenario, n: usize) -> Result<(Vec<Geometry>, Vec<[f64; 3]>), String> {
    if let FormationSpec::Explicit(list) = &spec.formation {
        if list.len() != n {
            return Err(format!("the formation lists {} geometries for {n} followers", list.len()));
        }
    }
    let geometries = geometries_for(&spec.formation, scenario, n)?;
    let starts = match &spec.formation {
        FormationSpec::Shape { name, .. } if name == SCENARIO_SHAPE => scenario.followers(n).into_iter().map(|(_, p)| p.into()).collect(),
        _ => geometries
            .iter()
            .map(|g| {
                let spot: Vector3<f64> = scenario.leader_start + to_control(g).offset();
                [spot[0], spot[1], scenario.follower_start[2]]
            })
            .collect(),
    };
    Ok((geometries, starts))
}

/// Validates `spec` against the live agents (ascending) and plans it; the error is the reason
/// given to the client.
pub fn plan(spec: &MissionSpec, live: &[AgentId]) -> Result<MissionPlan, String> {
    let scenario = Scenario::named(&spec.scenario).map_err(|e| e.to_string())?;
    spec.circumstance.parse::<Circumstance>().map_err(|e| e.to_string())?;
    let controller = controller(&spec.controller, spec.gamma)?;
    if spec.publish_every_steps == 0 {
        return Err("publish_every_steps must be >= 1".into());
    }
    let duration_s = spec.duration_s.unwrap_or(scenario.duration_s);
    if !(duration_s.is_finite() && duration_s > 0.0) {
        return Err(format!("duration must be a finite number of seconds > 0, got {duration_s}"));
    }
    let n = spec.followers as usize;
    let (geometries, follower_starts) = formation(spec, &scenario, n)?;
    if live.len() < n + 1 {
        return Err(format!("not enough agents: the mission needs {} (1 leader + {n} followers), {} live", n + 1, live.len()));
    }
    let leader = match spec.leader {
        Some(id) if live.contains(&id) => id,
        Some(id) => return Err(format!("requested leader {id} is not live")),
        None => live[0],
    };
    let followers: Vec<AgentId> = live.iter().copied().filter(|id| *id != leader).take(n).collect();
    let mut starts = vec![scenario.leader_start.into()];
    starts.extend(follower_starts);
    Ok(MissionPlan { spec: spec.clone(), scenario, controller, duration_s, leader, followers, geometries, starts })
}

#[cfg(test)]
mod tests {
    use super::*;
    use wire::ClockMode;

    pub(crate) fn spec() -> MissionSpec {
        MissionSpec {
            scenario: "path1".into(),
            controller: "hinf".into(),
            gamma: None,
            formation: FormationSpec::Shape { name: SCENARIO_SHAPE.into(), spacing_m: 1.0 },
            followers: 3,
            leader: None,
            clock: ClockMode::Lockstep,
            duration_s: Some(2.0),
            circumstance: "nominal".into(),
            publish_every_steps: 10,
        }
    }

    fn ids(n: u32) -> Vec<AgentId> {
        (1..=n).map(AgentId).collect()
    }

    #[test]
    fn the_scenario_formation_matches_the_offline_runner() {
        let plan = plan(&spec(), &ids(5)).expect("plan");
        let offline = Scenario::named("path1").expect("path1").followers(3);
        assert_eq!(plan.leader, AgentId(1));
        assert_eq!(plan.followers, ids(4)[1..].to_vec());
        for (i, (g, p)) in offline.iter().enumerate() {
            assert_eq!(plan.geometries[i], to_wire(g));
            assert_eq!(plan.starts[i + 1], <[f64; 3]>::from(*p));
        }
    }

    #[test]
    fn invalid_requests_are_refused_with_a_reason() {
        let refuse = |f: &dyn Fn(&mut MissionSpec), live: u32, word: &str| {
            let mut s = spec();
            f(&mut s);
            let reason = plan(&s, &ids(live)).expect_err("refused");
            assert!(reason.contains(word), "{reason:?} should mention {word:?}");
        };
        refuse(&|s| s.scenario = "path9".into(), 4, "path9");
        refuse(&|s| s.circumstance = "windy".into(), 4, "windy");
        refuse(&|s| s.controller = "pid".into(), 4, "pid");
        refuse(&|s| s.gamma = Some(0.9), 4, "Theorem 2");
        refuse(&|s| s.gamma = Some(1.0), 4, "gamma");
        refuse(&|s| {
            let g = Geometry { d_m: 2.0, rho_rad: 0.0, sigma_rad: 0.0 };
            s.formation = FormationSpec::Explicit(vec![g, g, g]);
        }, 4, "apart");
        refuse(&|s| s.formation = FormationSpec::Shape { name: "star".into(), spacing_m: 1.0 }, 4, "star");
        refuse(&|_| {}, 3, "not enough agents");
        refuse(&|s| s.leader = Some(AgentId(9)), 4, "not live");
    }

    #[test]
    fn replanning_keeps_the_shape_for_fewer_followers() {
        let scenario = Scenario::named("path1").expect("path1");
        let line = FormationSpec::Shape { name: "line".into(), spacing_m: 1.0 };
        assert_eq!(geometries_for(&line, &scenario, 2).expect("line").len(), 2);
        let two = geometries_for(&spec().formation, &scenario, 2).expect("spread");
        assert_eq!(two, spread(&scenario.geometry, 2).iter().map(to_wire).collect::<Vec<_>>());
    }
}
