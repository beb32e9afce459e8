//! From an [`Assignment`] to the flight core: the [`sim::fleet::Agent`] to step, the leader's
//! reference, and the controller, built exactly as the offline runner builds them (through
//! [`sim::RunSpec::agents`]) so a lockstep run performs the same floating-point operations.
//! The reference is the named scenario's, or the assignment's waypoint path; the gains are the
//! coordinator's final ones (designed or explicit, already checked), used as they come.

use control::{AttitudeGains, Controller, HinfGains, HinfIGains, IbsGains, Law, NominalModel};
use nalgebra::Vector3;
use plant::{State, Vehicle};
use sim::fleet::{Agent, Role as SimRole};
use sim::scenario::WAYPOINTS;
use sim::{Circumstance, ControllerKind, RunSpec, Scenario};
use wire::{Assignment, ControllerSpec, Role};

/// Why an assignment cannot be flown. The coordinator validates missions, so this means a
/// coordinator of a different build or a hand-written assignment.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlightError {
    #[error(transparent)]
    Scenario(#[from] sim::scenario::ScenarioError),
    #[error("default H-infinity design failed: {0}")]
    Design(#[from] control::GainError),
    #[error("a follower assignment without a geometry")]
    NoGeometry,
    #[error("role {0:?} cannot fly")]
    NotFlying(Role),
    #[error("dt_s must be finite and > 0, got {0}")]
    Step(f64),
    #[error("duration_s must be finite and >= 0, got {0}")]
    Duration(f64),
    #[error("waypoint reference: {0}")]
    Waypoints(#[from] sim::reference::WaypointError),
    #[error("scenario {0:?} and the waypoint reference disagree (waypoints go with {WAYPOINTS:?} only)")]
    ReferenceMismatch(String),
}

/// The resolved assignment: what the stepping loop needs besides the agent itself.
#[derive(Debug, Clone)]
pub struct Plan {
    pub assignment: Assignment,
    pub scenario: Scenario,
    /// Control steps of the mission: `round(duration_s / dt_s)`.
    pub steps: u64,
    /// Publishing period in control steps (>= 1).
    pub publish_every: u64,
}

impl Plan {
    pub fn new(assignment: &Assignment) -> Result<Self, FlightError> {
        if !(assignment.dt_s.is_finite() && assignment.dt_s > 0.0) {
            return Err(FlightError::Step(assignment.dt_s));
        }
        if !(assignment.duration_s.is_finite() && assignment.duration_s >= 0.0) {
            return Err(FlightError::Duration(assignment.duration_s));
        }
        match assignment.role {
            Role::Leader => {}
            Role::Follower if assignment.geometry.is_some() => {}
            Role::Follower => return Err(FlightError::NoGeometry),
            Role::Unassigned => return Err(FlightError::NotFlying(Role::Unassigned)),
        }
        Ok(Self {
            assignment: assignment.clone(),
            scenario: scenario_of(assignment)?,
            steps: (assignment.duration_s / assignment.dt_s).round() as u64,
            publish_every: u64::from(assignment.publish_every_steps.max(1)),
        })
    }

    /// The sim role of this assignment.
    pub fn role(&self) -> SimRole {
        match self.assignment.geometry {
            Some(g) if self.assignment.role == Role::Follower => SimRole::Follower(g.into()),
            _ => SimRole::Leader,
        }
    }

    /// A fresh agent at the assignment's start position: true parameters and disturbances of
    /// the circumstance for this role, exactly as `RunSpec::agents` makes them offline.
    pub fn fresh_agent(&self) -> Result<Agent, FlightError> {
        let a = &self.assignment;
        let circumstance: Circumstance = a.circumstance.parse()?;
        let mut spec = RunSpec::new(self.scenario.clone(), circumstance, ControllerKind::Hinf, 1)?;
        spec.dt_s = a.dt_s;
        let index = usize::from(a.role == Role::Follower);
        let mut agents = spec.agents(true);
        let mut agent = agents.swap_remove(index);
        let start = Vector3::from(a.start_position_m);
        agent.vehicle = Vehicle::new(agent.vehicle.params, State::at_rest(start, a.start_yaw_rad));
        agent.controller = self.controller(&spec);
        agent.role = self.role();
        Ok(agent)
    }

    /// Takes over `agent` for a later epoch of the same mission: the vehicle keeps its state,
    /// the controller is rebuilt (forgetting the IBS integral, since the target jumps to a new
    /// leader or geometry) and the role is replaced.
    pub fn retarget(&self, agent: &mut Agent) -> Result<(), FlightError> {
        let mut spec = RunSpec::new(self.scenario.clone(), Circumstance::Nominal, ControllerKind::Hinf, 1)?;
        spec.dt_s = self.assignment.dt_s;
        agent.controller = self.controller(&spec);
        agent.role = self.role();
        Ok(())
    }

    fn controller(&self, spec: &RunSpec) -> Controller {
        let (law, attitude) = law_of(&self.assignment.controller);
        Controller::new(law, attitude, NominalModel::from(&spec.params), self.assignment.dt_s)
    }
}

/// The leader's reference of an assignment. The waypoint scenario's geometry only places
/// followers' default starts, which an agent never uses (it starts at `start_position_m`).
fn scenario_of(a: &Assignment) -> Result<Scenario, FlightError> {
    match &a.reference {
        None if a.scenario != WAYPOINTS => Ok(Scenario::named(&a.scenario)?),
        Some(r) if a.scenario == WAYPOINTS => Ok(Scenario::waypoints(&r.points_m, r.cruise_mps)?),
        _ => Err(FlightError::ReferenceMismatch(a.scenario.clone())),
    }
}

/// The control law and attitude gains a [`ControllerSpec`] carries.
pub fn law_of(spec: &ControllerSpec) -> (Law, AttitudeGains) {
    let v = Vector3::from;
    match *spec {
        ControllerSpec::Hinf { k_p, k_v, k_zeta, k_eta } => {
            let gains = HinfGains { k_p: v(k_p), k_v: v(k_v), k_zeta: v(k_zeta), k_eta: v(k_eta) };
            (Law::Hinf(gains), gains.attitude())
        }
        ControllerSpec::Ibs { b, c, k, k_zeta, k_eta } => (
            Law::Ibs(IbsGains { b: v(b), c: v(c), k: v(k) }),
            AttitudeGains { k_zeta: v(k_zeta), k_eta: v(k_eta) },
        ),
        ControllerSpec::HinfI { k_p, k_v, k_zeta, k_eta, observer_rad_s } => {
            let hinf = HinfGains { k_p: v(k_p), k_v: v(k_v), k_zeta: v(k_zeta), k_eta: v(k_eta) };
            (Law::HinfI(HinfIGains { hinf, observer_rad_s: v(observer_rad_s) }), hinf.attitude())
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use wire::{AgentId, ClockMode, Geometry};

    pub(crate) fn assignment(role: Role) -> Assignment {
        let spec = RunSpec::new(
            Scenario::named("path1").expect("path1"),
            Circumstance::Nominal,
            ControllerKind::Hinf,
            1,
        )
        .expect("spec");
        let g = spec.hinf_gains;
        Assignment {
            mission: 1,
            epoch: 1,
            agent: AgentId(2),
            leader: AgentId(1),
            role,
            geometry: (role == Role::Follower).then_some(Geometry {
                d_m: 2.0,
                rho_rad: -0.5,
                sigma_rad: 0.5,
            }),
            controller: ControllerSpec::Hinf {
                k_p: g.k_p.into(),
                k_v: g.k_v.into(),
                k_zeta: g.k_zeta.into(),
                k_eta: g.k_eta.into(),
            },
            scenario: "path1".into(),
            start_position_m: [0.5, 0.0, 0.0],
            start_yaw_rad: 0.0,
            duration_s: 2.0,
            dt_s: 1e-3,
            clock: ClockMode::Lockstep,
            publish_every_steps: 10,
            circumstance: "nominal".into(),
            leader_timeout_ms: 500,
            reference: None,
            transition: None,
            failsafe: wire::Failsafe::DEFAULT,
        }
    }

    #[test]
    fn a_follower_is_built_like_the_offline_follower() {
        let plan = Plan::new(&assignment(Role::Follower)).expect("plan");
        let agent = plan.fresh_agent().expect("agent");
        let spec = RunSpec::new(
            Scenario::named("path1").expect("path1"),
            Circumstance::Nominal,
            ControllerKind::Hinf,
            1,
        )
        .expect("spec");
        let offline = &spec.agents(true)[1];
        assert_eq!(agent.controller, offline.controller);
        assert_eq!(agent.vehicle, offline.vehicle);
        assert_eq!(plan.steps, 2000);
        assert!(matches!(agent.role, SimRole::Follower(_)));
    }

    #[test]
    fn a_waypoint_assignment_flies_the_waypoint_path_with_the_given_gains() {
        let mut a = assignment(Role::Leader);
        a.scenario = WAYPOINTS.into();
        a.reference = Some(wire::WaypointReference {
            points_m: vec![[0.0, 0.0, 1.0], [2.0, 1.0, 1.5]],
            cruise_mps: 0.5,
        });
        a.controller =
            ControllerSpec::Hinf { k_p: [5.0; 3], k_v: [5.0; 3], k_zeta: [3.0; 3], k_eta: [1.0; 3] };
        let plan = Plan::new(&a).expect("plan");
        let end = plan.scenario.reference.natural_duration_s().expect("finite");
        assert!((plan.scenario.reference.sample(end).p - Vector3::new(2.0, 1.0, 1.5)).norm() < 1e-12);
        let agent = plan.fresh_agent().expect("agent");
        let (law, _) = law_of(&a.controller);
        assert_eq!(agent.controller.law, law, "the carried gains, as they are");
        a.scenario = "path1".into();
        assert_eq!(Plan::new(&a).err(), Some(FlightError::ReferenceMismatch("path1".into())));
        a.scenario = WAYPOINTS.into();
        a.reference = None;
        assert_eq!(Plan::new(&a).err(), Some(FlightError::ReferenceMismatch(WAYPOINTS.into())));
    }

    #[test]
    fn a_follower_without_geometry_is_refused() {
        let mut a = assignment(Role::Follower);
        a.geometry = None;
        assert_eq!(Plan::new(&a).err(), Some(FlightError::NoGeometry));
        a.scenario = "nowhere".into();
        a.role = Role::Leader;
        assert!(Plan::new(&a).is_err());
    }
}
