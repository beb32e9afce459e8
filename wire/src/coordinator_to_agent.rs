//! Published by the coordinator for the agents: each agent's assignment, and in lockstep mode
//! the clock.

use serde::{Deserialize, Serialize};

use crate::common::{ClockMode, Failsafe, Geometry, Role, WaypointReference};
use crate::ids::AgentId;

/// Controller and its gains, per axis: `[x, y, z]` for translation gains, `[phi, theta, psi]`
/// for attitude gains. Gains are final (already designed or checked by the coordinator).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ControllerSpec {
    /// 0: H-infinity law (MODEL.md section 5).
    Hinf { k_p: [f64; 3], k_v: [f64; 3], k_zeta: [f64; 3], k_eta: [f64; 3] },
    /// 1: integral backstepping (MODEL.md section 6), protected against integral windup.
    Ibs { b: [f64; 3], c: [f64; 3], k: [f64; 3], k_zeta: [f64; 3], k_eta: [f64; 3] },
    /// 2: hinf-i, H-infinity with a disturbance observer of bandwidth `observer_rad_s`
    /// (`docs/MODEL-hinf-i.md`).
    HinfI { k_p: [f64; 3], k_v: [f64; 3], k_zeta: [f64; 3], k_eta: [f64; 3], observer_rad_s: [f64; 3] },
}

/// Everything an agent needs to fly its part of a mission; published on
/// `swarm/{prefix}/agent/{id}/assignment`. A higher `epoch` replaces the previous assignment
/// (e.g. after a leader change); an agent ignores an older epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Assignment {
    pub mission: u64,
    pub epoch: u64,
    /// The agent this assignment is for.
    pub agent: AgentId,
    /// The formation's leader (the agent itself when `role` is `Leader`).
    pub leader: AgentId,
    pub role: Role,
    /// Where to fly relative to the leader; `Some` exactly for followers.
    pub geometry: Option<Geometry>,
    pub controller: ControllerSpec,
    /// Named scenario (e.g. `"path1"`): the leader's reference path; `"waypoints"` when
    /// `reference` carries the path instead.
    pub scenario: String,
    /// Initial position (m), world frame.
    pub start_position_m: [f64; 3],
    /// Initial yaw (rad); the other angles and all rates start at 0.
    pub start_yaw_rad: f64,
    /// Mission length (s).
    pub duration_s: f64,
    /// Control and integration step (s).
    pub dt_s: f64,
    pub clock: ClockMode,
    /// Sample-and-hold exchange: publish the state every N control steps (N >= 1).
    pub publish_every_steps: u32,
    /// Named circumstance (e.g. `"nominal"`, `"disturbed"`): disturbances and parameter changes.
    pub circumstance: String,
    /// A follower whose newest leader sample is older than this goes to `Mode::Hold`.
    pub leader_timeout_ms: u32,
    /// The leader's reference through waypoints; `Some` exactly when `scenario` is
    /// `"waypoints"`. Every member gets it (a follower may become the leader).
    pub reference: Option<WaypointReference>,
    /// Land delay, separation, descent speed and the geofence (resolved: the coordinator has
    /// filled in the default box).
    pub failsafe: Failsafe,
}

/// Lockstep clock on `swarm/{prefix}/clock`: "compute control step `step`". The next tick comes
/// once every agent has acknowledged this one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ClockTick {
    pub mission: u64,
    pub epoch: u64,
    pub step: u64,
}

crate::codec::wire_messages!(Assignment => "Assignment", ClockTick => "ClockTick");
