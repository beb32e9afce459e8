//! Sent by any client (the `swarm estop` command, the web service, an operator's script) straight
//! to the agents on `swarm/{prefix}/estop`: agents subscribe to it themselves, so it works when
//! the coordinator is dead.

use serde::{Deserialize, Serialize};

use crate::ids::AgentId;

/// Emergency stop of some or all agents of a prefix. It latches: an agent that took it stays
/// down until an assignment of a newer mission.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EStop {
    /// The agents concerned; `None` for every agent of the prefix. At most
    /// [`EStop::MAX_AGENTS`] ids (a longer list is refused by the receiver).
    pub agents: Option<Vec<AgentId>>,
    pub action: EStopAction,
}

impl EStop {
    /// Bound on the id list an agent accepts.
    pub const MAX_AGENTS: usize = 4096;

    /// Whether this e-stop is for `agent`.
    #[must_use]
    pub fn concerns(&self, agent: AgentId) -> bool {
        self.agents.as_ref().is_none_or(|ids| ids.contains(&agent))
    }
}

/// What an e-stopped agent does. Variants are encoded by position: only append.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum EStopAction {
    /// 0: land now (descend at `land_speed_mps` and stop on the ground); also the land command.
    Land,
    /// 1: cut the rotors: the vehicle falls and rests where it hits the ground.
    Cut,
}

crate::codec::wire_messages!(EStop => "EStop");
