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
//! - Reference: the named scenario's, or with `reference` a waypoint path
//!   ([`Scenario::through_waypoints`], scenario name `waypoints`).
//! - Controller ([`controller`]): H-infinity gains explicit (checked by Theorem 2 for `gamma`
//!   and the weights) or designed from `gamma` and the weights; IBS gains explicit or default,
//!   validated, with the H-infinity attitude gains.
//! - Reform ([`reform`]): a new leader and/or formation for the running members; the rule is
//!   in the `handlers` module docs.
//! - Adoption ([`from_assignments`]): the plan of a running mission rebuilt from the
//!   assignments its members fly, after a coordinator restart.

use control::formation::{check_separation, shape, spread};
use control::{HinfDesign, HinfGains, HinfIDesign, IbsGains};
use nalgebra::Vector3;
use plant::VehicleParams;
use sim::scenario::WAYPOINTS;
use sim::{Circumstance, ControllerKind, Scenario};
use wire::{
    bounds, AgentId, BreachAction, ControllerSpec, Failsafe, FormationSpec, Geofence, Geometry, MissionSpec,
};

pub use control::formation::MIN_SEPARATION_M;
/// Control and integration step of every mission (MODEL.md section 2).
pub const DT_S: f64 = 1e-3;
// The wire bounds restate limits of the flight core (wire depends on no workspace crate).
const _: () = assert!(bounds::MAX_FOLLOWERS as usize == sim::config::MAX_FOLLOWERS);
const _: () = assert!(bounds::MAX_CRUISE_MPS == sim::reference::MAX_CRUISE_MPS);
const _: () = assert!(bounds::MAX_DT_S >= DT_S && bounds::MIN_DT_S <= DT_S);
const _: () = assert!(bounds::MAX_OBSERVER_RAD_S == sim::config::MAX_OBSERVER_RAD_S);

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
    /// The spec's failsafe parameters with the geofence resolved (always `Some`).
    pub failsafe: Failsafe,
}

impl MissionPlan {
    pub fn steps(&self) -> u64 {
        (self.duration_s / DT_S).round() as u64
    }
}

/// The controller and its final gains. H-infinity: the design of Theorem 2 for `gamma` and the
/// weights (the defaults of MODEL.md section 5 for what is not given), or the explicit gains checked against every
/// condition of it; a refusal names the violated condition. IBS: the explicit or default
/// gains, validated, with the H-infinity attitude gains (the offline runner's choice). hinf-i:
/// designed from `gamma` and the weights (explicit gains refused); a refusal names (D1).
pub fn controller(spec: &MissionSpec) -> Result<ControllerSpec, String> {
    let kind: ControllerKind = spec.controller.parse()?;
    if spec.observer_rad_s.is_some() && kind != ControllerKind::HinfI {
        return Err(format!("observer_rad_s is hinf-i's observer bandwidth; {kind} has no observer"));
    }
    let j = VehicleParams::TABLE_I.inertia_kg_m2;
    let mut design = HinfDesign::default();
    design.gamma = spec.gamma.unwrap_or(design.gamma);
    if let Some(w) = &spec.weights {
        (design.w1, design.w2, design.w3, design.w4) = (w.w1.into(), w.w2.into(), w.w3.into(), w.w4.into());
    }
    let hinf_gains = || {
        let g = match &spec.hinf_gains {
            Some(k) => HinfGains {
                k_p: k.k_p.into(),
                k_v: k.k_v.into(),
                k_zeta: k.k_zeta.into(),
                k_eta: k.k_eta.into(),
            },
            None => design.design(&j).map_err(|e| format!("gains fail Theorem 2: {e}"))?,
        };
        design.check(&g, &j).map_err(|e| format!("gains fail Theorem 2: {e}"))?;
        Ok::<_, String>(g)
    };
    Ok(match kind {
        ControllerKind::Hinf => {
            let g = hinf_gains()?;
            ControllerSpec::Hinf {
                k_p: g.k_p.into(),
                k_v: g.k_v.into(),
                k_zeta: g.k_zeta.into(),
                k_eta: g.k_eta.into(),
            }
        }
        ControllerKind::Ibs => {
            let g = hinf_gains()?;
            let ibs = spec.ibs_gains.map_or_else(IbsGains::default, |i| IbsGains {
                b: i.b.into(),
                c: i.c.into(),
                k: i.k.into(),
            });
            ibs.validate().map_err(|e| format!("IBS gains: {e}"))?;
            ControllerSpec::Ibs {
                b: ibs.b.into(),
                c: ibs.c.into(),
                k: ibs.k.into(),
                k_zeta: g.k_zeta.into(),
                k_eta: g.k_eta.into(),
            }
        }
        ControllerKind::HinfI => {
            if spec.hinf_gains.is_some() {
                return Err(
                    "hinf-i designs its gains from gamma and the weights; explicit gains are for hinf".into(),
                );
            }
            let observer_rad_s =
                spec.observer_rad_s.map_or(HinfIDesign::default().observer_rad_s, |l| l.into());
            let i = HinfIDesign { hinf: design, observer_rad_s }
                .design(&j)
                .map_err(|e| format!("gains fail the hinf-i design: {e}"))?;
            ControllerSpec::HinfI {
                k_p: i.hinf.k_p.into(),
                k_v: i.hinf.k_v.into(),
                k_zeta: i.hinf.k_zeta.into(),
                k_eta: i.hinf.k_eta.into(),
                observer_rad_s: i.observer_rad_s.into(),
            }
        }
        ControllerKind::IbsUnprotected => return Err(format!("{kind} is for offline comparison only")),
    })
}

/// The formation's geometries for `n` followers.
pub fn geometries_for(
    formation: &FormationSpec,
    scenario: &Scenario,
    n: usize,
) -> Result<Vec<Geometry>, String> {
    let geometries = match formation {
        FormationSpec::Shape { name, .. } if name == SCENARIO_SHAPE => spread(&scenario.geometry, n),
        FormationSpec::Shape { name, spacing_m } => shape(name, n, *spacing_m).map_err(|e| e.to_string())?,
        FormationSpec::Explicit(list) if list.len() < n => {
            return Err(format!("the formation lists {} geometries for {n} followers", list.len()));
        }
        FormationSpec::Explicit(list) => {
            let geometries: Vec<control::Geometry> = list.iter().take(n).map(|&g| g.into()).collect();
            for (i, g) in geometries.iter().enumerate() {
                g.validate().map_err(|e| format!("geometry {i}: {e}"))?;
            }
            geometries
        }
    };
    check_separation(&geometries, MIN_SEPARATION_M).map_err(|e| format!("formation refused: {e}"))?;
    Ok(geometries.into_iter().map(Geometry::from).collect())
}

/// Geometries and start positions of the mission's followers.
fn formation(
    spec: &MissionSpec,
    scenario: &Scenario,
    n: usize,
) -> Result<(Vec<Geometry>, Vec<[f64; 3]>), String> {
    if let FormationSpec::Explicit(list) = &spec.formation {
        if list.len() != n {
            return Err(format!("the formation lists {} geometries for {n} followers", list.len()));
        }
    }
    let geometries = geometries_for(&spec.formation, scenario, n)?;
    let starts = match &spec.formation {
        FormationSpec::Shape { name, .. } if name == SCENARIO_SHAPE => {
            scenario.followers(n).into_iter().map(|(_, p)| p.into()).collect()
        }
        _ => geometries
            .iter()
            .map(|g| {
                let spot: Vector3<f64> = scenario.leader_start + control::Geometry::from(*g).offset();
                [spot[0], spot[1], scenario.follower_start[2]]
            })
            .collect(),
    };
    Ok((geometries, starts))
}

/// Validates `spec` against the live agents (ascending) and plans it; the error is the reason
/// given to the client.
///
/// Every number is first checked against its documented bound ([`wire::bounds::mission_spec`]),
/// and the follower count against the live roster, before anything is sized by it.
pub fn plan(spec: &MissionSpec, live: &[AgentId]) -> Result<MissionPlan, String> {
    bounds::mission_spec(spec).map_err(|e| e.to_string())?;
    let n = spec.followers as usize;
    if live.len() < n + 1 {
        return Err(format!(
            "not enough agents: the mission needs {} (1 leader + {n} followers), {} live",
            n + 1,
            live.len()
        ));
    }
    let scenario = scenario(spec)?;
    spec.circumstance.parse::<Circumstance>().map_err(|e| e.to_string())?;
    let controller = controller(spec)?;
    bounds::controller(&controller).map_err(|e| format!("the designed gains are out of bounds: {e}"))?;
    // A waypoint path's own length is bounded too (far points at a low cruise speed).
    let duration_s = bounds::duration_s("duration_s", spec.duration_s.unwrap_or(scenario.duration_s))
        .map_err(|e| e.to_string())?;
    let (geometries, follower_starts) = formation(spec, &scenario, n)?;
    let leader = match spec.leader {
        Some(id) if live.contains(&id) => id,
        Some(id) => return Err(format!("requested leader {id} is not live")),
        None => live[0],
    };
    let followers: Vec<AgentId> = live.iter().copied().filter(|id| *id != leader).take(n).collect();
    let mut starts = vec![scenario.leader_start.into()];
    starts.extend(follower_starts);
    let failsafe = failsafe(spec, &scenario, duration_s, &starts, &geometries)?;
    Ok(MissionPlan {
        spec: spec.clone(),
        scenario,
        controller,
        duration_s,
        leader,
        followers,
        geometries,
        starts,
        failsafe,
    })
}

/// Margin of the default geofence around everything the mission plans to fly (m): room for
/// the transients of the disturbed circumstances without ever fencing a nominal flight.
pub const GEOFENCE_MARGIN_M: f64 = 10.0;
/// Lowest z of the default geofence (m): below the ground, so landing never breaches it.
pub const GEOFENCE_FLOOR_M: f64 = -1.0;

/// The spec's failsafe parameters (defaults for what is not given), checked, with the geofence
/// resolved: the client's box, which must contain every start, or the default box: the
/// reference sampled every 0.1 s and the starts, grown by the largest formation distance plus
/// [`GEOFENCE_MARGIN_M`], from [`GEOFENCE_FLOOR_M`] up.
pub fn failsafe(
    spec: &MissionSpec,
    scenario: &Scenario,
    duration_s: f64,
    starts: &[[f64; 3]],
    geometries: &[Geometry],
) -> Result<Failsafe, String> {
    let f = spec.failsafe.unwrap_or_default();
    if f.land_after_ms == 0 {
        return Err("failsafe.land_after_ms must be >= 1".into());
    }
    if !(f.min_separation_m.is_finite() && f.min_separation_m > 0.0 && f.min_separation_m <= 100.0) {
        return Err(format!("failsafe.min_separation_m must be in (0, 100] m, got {}", f.min_separation_m));
    }
    if !(f.land_speed_mps.is_finite() && f.land_speed_mps > 0.0 && f.land_speed_mps <= 5.0) {
        return Err(format!("failsafe.land_speed_mps must be in (0, 5] m/s, got {}", f.land_speed_mps));
    }
    let fence = match f.geofence {
        Some(g) => {
            let finite = g.min_m.iter().chain(&g.max_m).all(|v| v.is_finite());
            if !finite || (0..3).any(|i| g.min_m[i] >= g.max_m[i]) {
                return Err("failsafe.geofence needs finite bounds with min_m < max_m on every axis".into());
            }
            if let Some(p) = starts.iter().find(|p| (0..3).any(|i| p[i] < g.min_m[i] || p[i] > g.max_m[i])) {
                return Err(format!("failsafe.geofence does not contain the start position {p:?}"));
            }
            g
        }
        None => default_geofence(scenario, duration_s, starts, geometries),
    };
    Ok(Failsafe { geofence: Some(fence), ..f })
}

fn default_geofence(
    scenario: &Scenario,
    duration_s: f64,
    starts: &[[f64; 3]],
    geometries: &[Geometry],
) -> Geofence {
    let samples = (duration_s / 0.1).ceil().clamp(1.0, 1e6) as usize;
    let path = (0..=samples).map(|i| {
        let p = scenario.reference.sample(duration_s * i as f64 / samples as f64).p;
        [p.x, p.y, p.z]
    });
    let (mut min_m, mut max_m) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in path.chain(starts.iter().copied()) {
        for i in 0..3 {
            min_m[i] = min_m[i].min(p[i]);
            max_m[i] = max_m[i].max(p[i]);
        }
    }
    let reach = geometries.iter().map(|g| g.d_m.abs()).fold(0.0, f64::max) + GEOFENCE_MARGIN_M;
    Geofence {
        min_m: [min_m[0] - reach, min_m[1] - reach, GEOFENCE_FLOOR_M.min(min_m[2] - reach)],
        max_m: [max_m[0] + reach, max_m[1] + reach, max_m[2] + reach],
        on_breach: BreachAction::Hold,
    }
}

/// The scenario flown: the named one, or the waypoint path (which needs the name `waypoints`,
/// so that an agent reading the name alone never flies another path).
pub fn scenario(spec: &MissionSpec) -> Result<Scenario, String> {
    match &spec.reference {
        None => Scenario::named(&spec.scenario).map_err(|e| e.to_string()),
        Some(_) if spec.scenario != WAYPOINTS => {
            Err(format!("a waypoint reference needs scenario {WAYPOINTS:?}, got {:?}", spec.scenario))
        }
        Some(r) => Scenario::waypoints(&r.points_m, r.cruise_mps).map_err(|e| format!("reference: {e}")),
    }
}

/// The members and geometries after a [`reform`].
#[derive(Debug, Clone, PartialEq)]
pub struct Reformed {
    pub leader: AgentId,
    /// In formation order.
    pub followers: Vec<AgentId>,
    pub geometries: Vec<Geometry>,
    /// The mission's formation from now on (re-planning after a leader loss starts from it).
    pub formation: FormationSpec,
}

/// The current members, the current formation and what is asked; `live` tells whether an
/// agent's liveliness token is present. A new leader that is a follower swaps places with the
/// old leader (who takes its slot in the follower order); the formation (new, or else the
/// current one) is laid out on the resulting order.
pub fn reform(
    current: (&FormationSpec, AgentId, &[AgentId]),
    scenario: &Scenario,
    live: impl Fn(AgentId) -> bool,
    formation: Option<&FormationSpec>,
    leader: Option<AgentId>,
) -> Result<Reformed, String> {
    let (current_formation, old, followers) = current;
    let mut followers = followers.to_vec();
    let new = match leader {
        None => old,
        Some(id) if id == old => old,
        Some(id) => {
            let Some(slot) = followers.iter().position(|f| *f == id) else {
                let members: Vec<String> =
                    std::iter::once(old).chain(followers.iter().copied()).map(|a| a.to_string()).collect();
                return Err(format!(
                    "leader {id} is not a member of the mission (members: {})",
                    members.join(", ")
                ));
            };
            if !live(id) {
                return Err(format!("leader {id} is not live"));
            }
            followers[slot] = old;
            id
        }
    };
    let n = followers.len();
    // A new explicit list must fit exactly; the current one may be longer (after a loss).
    if let Some(FormationSpec::Explicit(list)) = formation {
        if list.len() != n {
            return Err(format!("the formation lists {} geometries for {n} followers", list.len()));
        }
    }
    let formation = formation.unwrap_or(current_formation).clone();
    let geometries = geometries_for(&formation, scenario, n)?;
    Ok(Reformed { leader: new, followers, geometries, formation })
}

mod adopted;
pub use adopted::from_assignments;

#[cfg(test)]
mod bounds_tests;

#[cfg(test)]
mod tests;
