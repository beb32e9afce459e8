//! Published by the coordinator for everyone (agents, web layer, monitors) on
//! `swarm/{prefix}/event`.

use serde::{Deserialize, Serialize};

use crate::common::Lifecycle;
use crate::ids::AgentId;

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
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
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
}

crate::codec::wire_messages!(Event => "Event");
