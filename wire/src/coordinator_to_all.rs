//! Events for everyone (agents, web layer, monitors): the coordinator's on
//! `swarm/{prefix}/event`, each agent's about itself on `swarm/{prefix}/agent/{id}/event`
//! ([`EventKind::origin`] says which kind goes where); and the coordinator's command journal
//! for recorders on `swarm/{prefix}/journal`.

use serde::{Deserialize, Serialize};

use crate::client_to_coordinator::{MissionReply, MissionRequest};
use crate::common::{BreachAction, Lifecycle};
use crate::ids::AgentId;

/// One command the coordinator answered, published on `swarm/{prefix}/journal` once the reply
/// is sent: queries and replies are point to point in zenoh, so this is how a recorder (a
/// subscriber) sees them. `Status` requests are not journaled: they change nothing and
/// dashboards poll them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandJournal {
    /// The request as it decoded; `None` when it did not (the reply says why).
    pub request: Option<MissionRequest>,
    pub reply: MissionReply,
}

/// Something that happened to a mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    pub mission: u64,
    /// Assignment epoch at the time of the event.
    pub epoch: u64,
    /// Mission time (s) (0 before the mission runs).
    pub time_s: f64,
    pub kind: EventKind,
}

/// What happened. Variants are encoded by position: only append.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum EventKind {
    /// 0: the mission entered this lifecycle state.
    MissionState(Lifecycle),
    /// 1: a new leader was chosen (`old` is `None` for the first one).
    LeaderChanged { old: Option<AgentId>, new: AgentId },
    /// 2: an agent's liveliness token appeared.
    AgentJoined(AgentId),
    /// 3: an agent's liveliness token disappeared.
    AgentLost(AgentId),
    /// 4: an agent went to `Mode::Hold`.
    Hold(AgentId),
    /// 5: an agent left `Mode::Hold`.
    Resumed(AgentId),
    /// 6: the mission completed; its metrics (MODEL.md section 8) as a JSON object.
    Completed { metrics_json: String },
    /// 7: the formation was changed on request (`Reform`): the leader and the followers in
    /// formation order (follower `i` flies geometry `i`) of the new epoch.
    FormationChanged { leader: AgentId, followers: Vec<AgentId> },
    /// 8: an agent stopped at its geofence (published by that agent): where it stopped (m) and
    /// what follows.
    GeofenceBreach { agent: AgentId, position_m: [f64; 3], action: BreachAction },
    /// 9: an agent predicted a neighbour closer than `min_separation_m` and holds (published by
    /// that agent): the neighbour and their distance when it fired (m).
    SeparationViolation { agent: AgentId, neighbour: AgentId, distance_m: f64 },
    /// 10: an agent started landing (published by that agent).
    Landing { agent: AgentId, reason: LandReason },
    /// 11: an agent is on the ground (published by that agent).
    Landed(AgentId),
}

impl EventKind {
    /// The agent that publishes this kind about itself (on its own `agent/{id}/event` key), or
    /// `None` for the coordinator's kinds (on the shared `event` key).
    #[must_use]
    pub fn origin(&self) -> Option<AgentId> {
        match self {
            Self::Hold(agent)
            | Self::Resumed(agent)
            | Self::Landed(agent)
            | Self::GeofenceBreach { agent, .. }
            | Self::SeparationViolation { agent, .. }
            | Self::Landing { agent, .. } => Some(*agent),
            Self::MissionState(_)
            | Self::LeaderChanged { .. }
            | Self::AgentJoined(_)
            | Self::AgentLost(_)
            | Self::Completed { .. }
            | Self::FormationChanged { .. } => None,
        }
    }
}

/// Why an agent lands. Variants are encoded by position: only append.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum LandReason {
    /// 0: it held longer than `land_after_ms`.
    HoldTimeout,
    /// 1: an e-stop (or land command) on `swarm/{prefix}/estop` with `EStopAction::Land`.
    EStop,
    /// 2: an e-stop with `EStopAction::Cut`: rotors off, it falls.
    Cut,
    /// 3: it breached the geofence and `on_breach` is `Land` or `Abort`.
    Geofence,
    /// 4: its controller produced a non-finite command it could not recover from.
    Fault,
}

crate::codec::wire_messages!(Event => "Event", CommandJournal => "CommandJournal");
