//! What the WebSocket clients receive: one JSON [`Frame`] per batch, carrying every agent's
//! latest state and the events since the previous frame.
//!
//! ```json
//! {"seq": 12, "mission": 1, "built_unix_ms": 1.7e12, "oldest_sample_unix_ms": 1.7e12,
//!  "dropped": 0, "agents": [{"id": 0, "role": "leader", "mode": "flying", "p_m": [2, 0, 1], ...,
//!    "link": {"loss_rate": 0.01, "received": 990, "lost": 10}}],
//!  "events": [{"mission": 1, "kind": "leader_changed", "agent": 0, ...}]}
//! ```

use serde::Serialize;
use wire::{EventKind, Lifecycle, Mode, Role};

use super::link::LinkView;
use crate::api::body::HealthView;

/// One agent in a frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentFrame {
    pub id: u32,
    pub mission: u64,
    /// Its liveliness token is present.
    pub present: bool,
    pub role: &'static str,
    pub mode: &'static str,
    pub epoch: u64,
    pub step: u64,
    /// Mission time of the sample (s).
    pub time_s: f64,
    pub p_m: [f64; 3],
    pub v_mps: [f64; 3],
    /// `phi, theta, psi` (rad).
    pub att_rad: [f64; 3],
    pub thrust_n: f64,
    pub formation_error_m: Option<f64>,
    /// `|p_L - p_F|` to the mission's leader (m); none for the leader itself.
    pub leader_distance_m: Option<f64>,
    pub health: HealthView,
    /// Loss of this agent's states on their way here, from the gaps in their `seq`; with
    /// `health.leader_age_ms` the dashboard's link health.
    pub link: LinkView,
    /// Since this service received the sample (ms).
    pub age_ms: u64,
}

/// A coordinator event, flattened for JavaScript.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventFrame {
    pub mission: u64,
    pub epoch: u64,
    pub time_s: f64,
    /// `mission_state`, `leader_changed`, `agent_joined`, `agent_lost`, `hold`, `resumed`,
    /// `completed`, `formation_changed` (`agent` is the leader, `followers` in formation order).
    pub kind: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub agent: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub old: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lifecycle: Option<&'static str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub metrics: Option<serde_json::Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub followers: Option<Vec<u32>>,
}

impl EventFrame {
    #[must_use]
    pub fn from_wire(e: &wire::Event) -> Self {
        let mut f = Self {
            mission: e.mission,
            epoch: e.epoch,
            time_s: e.time_s,
            kind: "",
            agent: None,
            old: None,
            lifecycle: None,
            metrics: None,
            followers: None,
        };
        match &e.kind {
            EventKind::MissionState(l) => {
                f.kind = "mission_state";
                f.lifecycle = Some(lifecycle_name(*l));
            }
            EventKind::LeaderChanged { old, new } => {
                f.kind = "leader_changed";
                f.agent = Some(new.0);
                f.old = old.map(|a| a.0);
            }
            EventKind::AgentJoined(a) => (f.kind, f.agent) = ("agent_joined", Some(a.0)),
            EventKind::AgentLost(a) => (f.kind, f.agent) = ("agent_lost", Some(a.0)),
            EventKind::Hold(a) => (f.kind, f.agent) = ("hold", Some(a.0)),
            EventKind::Resumed(a) => (f.kind, f.agent) = ("resumed", Some(a.0)),
            EventKind::Completed { metrics_json } => {
                f.kind = "completed";
                f.metrics = Some(parse_metrics(metrics_json));
            }
            EventKind::FormationChanged { leader, followers } => {
                f.kind = "formation_changed";
                f.agent = Some(leader.0);
                f.followers = Some(followers.iter().map(|a| a.0).collect());
            }
            EventKind::GeofenceBreach { agent, .. } => (f.kind, f.agent) = ("geofence_breach", Some(agent.0)),
            EventKind::SeparationViolation { agent, .. } => {
                (f.kind, f.agent) = ("separation_violation", Some(agent.0));
            }
            EventKind::Landing { agent, .. } => (f.kind, f.agent) = ("landing", Some(agent.0)),
            EventKind::Landed(a) => (f.kind, f.agent) = ("landed", Some(a.0)),
        }
        f
    }
}

/// The coordinator's metrics JSON, or the raw text if it is not JSON.
#[must_use]
pub fn parse_metrics(text: &str) -> serde_json::Value {
    serde_json::from_str(text).unwrap_or_else(|_| serde_json::Value::String(text.to_string()))
}

/// One frame as built by the telemetry task (shared by every client via `Arc`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Frame {
    /// Batch counter of the telemetry task (shared by all streams).
    pub seq: u64,
    /// The mission of a per-mission stream; none on the all-missions stream.
    pub mission: Option<u64>,
    /// When the batch was built (ms since the Unix epoch).
    pub built_unix_ms: f64,
    /// When the oldest sample new in this batch arrived (ms since the Unix epoch): the frame
    /// age a client measures is `now - oldest_sample_unix_ms`.
    pub oldest_sample_unix_ms: Option<f64>,
    pub agents: Vec<AgentFrame>,
    pub events: Vec<EventFrame>,
}

/// What one client is sent: the newest frame, the events of frames it skipped for its rate,
/// and how many frames it lost for being slow.
#[derive(Debug, Serialize)]
pub struct Outgoing<'a> {
    pub seq: u64,
    pub mission: Option<u64>,
    pub built_unix_ms: f64,
    pub oldest_sample_unix_ms: Option<f64>,
    /// Frames this client lost because it did not keep up, since it connected.
    pub dropped: u64,
    pub agents: &'a [AgentFrame],
    pub events: &'a [EventFrame],
}

/// All the frames of one batch: the all-missions frame and one per mission that changed.
#[derive(Debug, Clone, PartialEq)]
pub struct Batch {
    pub all: Frame,
    pub missions: Vec<Frame>,
}

impl Batch {
    /// The frame for a stream: `None` for all missions, else that mission's (if it changed).
    #[must_use]
    pub fn for_stream(&self, mission: Option<u64>) -> Option<&Frame> {
        match mission {
            None => Some(&self.all),
            Some(id) => self.missions.iter().find(|f| f.mission == Some(id)),
        }
    }
}

/// `wire::Role::name`, beside the other names of this module.
#[must_use]
pub fn role_name(r: Role) -> &'static str {
    r.name()
}

#[must_use]
pub fn mode_name(m: Mode) -> &'static str {
    match m {
        Mode::Idle => "idle",
        Mode::Waiting => "waiting",
        Mode::Flying => "flying",
        Mode::Hold => "hold",
        Mode::Done => "done",
        Mode::Landing => "landing",
        Mode::Landed => "landed",
    }
}

#[must_use]
pub fn lifecycle_name(l: Lifecycle) -> &'static str {
    match l {
        Lifecycle::Created => "created",
        Lifecycle::Assigning => "assigning",
        Lifecycle::Running => "running",
        Lifecycle::Completed => "completed",
        Lifecycle::Aborted => "aborted",
    }
}
