//! The coordinator's queryable on `swarm/{prefix}/command`: a client sends a
//! [`MissionRequest`] as the query payload and gets one [`MissionReply`] back.

use serde::{Deserialize, Serialize};

use crate::agent_to_all::Mode;
use crate::common::{ClockMode, Failsafe, Geometry, Lifecycle, Role, WaypointReference};
use crate::ids::AgentId;

/// What a client asks of the coordinator.
// One request per command, decoded once: a large `Start` costs nothing worth a `Box` in
// every client's constructor.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum MissionRequest {
    /// 0: start a mission with the given spec.
    Start(MissionSpec),
    /// 1: stop (abort) a mission.
    Stop { mission: u64 },
    /// 2: report a mission; `None` means the current (or most recent) one.
    Status { mission: Option<u64> },
    /// 3: change the formation and/or the leader of a running mission (a new epoch).
    /// `formation: None` keeps the current one; `leader: None` keeps the current leader.
    Reform { mission: u64, formation: Option<FormationSpec>, leader: Option<AgentId> },
}

/// A mission as a client describes it. Names are resolved and checked by the coordinator,
/// which refuses what it does not know.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MissionSpec {
    /// Named scenario, e.g. `"path1"`.
    pub scenario: String,
    /// `"hinf"`, `"ibs"` or `"hinf-i"`.
    pub controller: String,
    /// H-infinity attenuation level (> 1); `None` for the default design.
    pub gamma: Option<f64>,
    pub formation: FormationSpec,
    /// Number of followers (agents beyond the leader).
    pub followers: u32,
    /// Preferred leader; `None` lets the coordinator choose.
    pub leader: Option<AgentId>,
    pub clock: ClockMode,
    /// `None` for the scenario's own duration.
    pub duration_s: Option<f64>,
    /// Named circumstance, e.g. `"nominal"`.
    pub circumstance: String,
    /// Sample-and-hold exchange period in control steps (>= 1).
    pub publish_every_steps: u32,
    /// A waypoint reference instead of the named scenario's (then `scenario` is
    /// `"waypoints"`).
    pub reference: Option<WaypointReference>,
    /// H-infinity weights W1..W4 for the Theorem 2 design; `None` for the defaults.
    pub weights: Option<HinfWeights>,
    /// Explicit H-infinity gains, checked against Theorem 2 for `gamma` and `weights`;
    /// `None` designs them. Their attitude part also serves the IBS controller.
    pub hinf_gains: Option<HinfGainSet>,
    /// Explicit IBS gains (each > 0); `None` for the defaults b = c = 2, k = 1.
    pub ibs_gains: Option<IbsGainSet>,
    /// Failsafe parameters; `None` for [`Failsafe::DEFAULT`]. A `None` geofence is a generous
    /// box around the reference.
    pub failsafe: Option<Failsafe>,
    /// hinf-i's disturbance-observer bandwidth L per axis `[x, y, z]` (rad/s, each in
    /// `(0, MAX_OBSERVER_RAD_S]`); `None` for 20 rad/s. Only for `controller = "hinf-i"`.
    pub observer_rad_s: Option<[f64; 3]>,
}

/// Theorem 2 weights, per axis `[x, y, z]` (W2, W4: `[phi, theta, psi]`); each > 0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HinfWeights {
    pub w1: [f64; 3],
    pub w2: [f64; 3],
    pub w3: [f64; 3],
    pub w4: [f64; 3],
}

/// H-infinity gains per axis (translation `[x, y, z]`, attitude `[phi, theta, psi]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HinfGainSet {
    pub k_p: [f64; 3],
    pub k_v: [f64; 3],
    pub k_zeta: [f64; 3],
    pub k_eta: [f64; 3],
}

/// Integral-backstepping translational gains per axis `[x, y, z]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IbsGainSet {
    pub b: [f64; 3],
    pub c: [f64; 3],
    pub k: [f64; 3],
}

/// How followers are placed around the leader.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum FormationSpec {
    /// 0: a named shape (`"line"`, `"v"`, `"column"`, `"ring"`) with this spacing (m).
    Shape { name: String, spacing_m: f64 },
    /// 1: one geometry per follower, in order.
    Explicit(Vec<Geometry>),
}

/// The coordinator's answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum MissionReply {
    /// 0: mission started with this number, first epoch and leader.
    Accepted { mission: u64, epoch: u64, leader: AgentId },
    /// 1: request refused; the reason says what is wrong.
    Refused { reason: String },
    /// 2: the state of a mission.
    Status(StatusReport),
    /// 3: the mission is stopped (answer to `Stop`).
    Stopped { mission: u64 },
    /// 4: the formation was changed (answer to `Reform`): the new epoch and leader.
    Reformed { mission: u64, epoch: u64, leader: AgentId },
}

/// A mission as the coordinator sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatusReport {
    pub mission: u64,
    pub lifecycle: Lifecycle,
    pub epoch: u64,
    /// `None` before a leader is chosen.
    pub leader: Option<AgentId>,
    pub agents: Vec<AgentStatus>,
}

/// One agent in a [`StatusReport`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct AgentStatus {
    pub agent: AgentId,
    pub role: Role,
    pub mode: Mode,
    /// Time since the coordinator last received the agent's state (ms).
    pub last_seen_ms: u64,
}

crate::codec::wire_messages!(MissionRequest => "MissionRequest", MissionReply => "MissionReply");
