//! What a run recorder writes (`tests/src/bin/lab-recorder.rs`): one JSON [`Record`] per line,
//! every state, event and assignment of one prefix with its arrival time, so that a run can be
//! checked afterwards ([`super::invariants`]) and kept as evidence.

use serde::{Deserialize, Serialize};
use wire::{AgentState, Assignment, Event};

/// One message as it arrived at the recorder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Arrival time ([`super::faults::wall_us`]).
    pub t_us: u64,
    pub what: Payload,
}

/// The message.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Payload {
    State(AgentState),
    Event(Event),
    Assignment(Assignment),
}

impl Record {
    /// The record as one line of JSON.
    #[must_use]
    pub fn to_line(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(|e| format!("{{\"unserialisable\": \"{e}\"}}"))
    }

    /// The state, if this is one.
    #[must_use]
    pub fn state(&self) -> Option<&AgentState> {
        match &self.what {
            Payload::State(s) => Some(s),
            _ => None,
        }
    }

    /// The event, if this is one.
    #[must_use]
    pub fn event(&self) -> Option<&Event> {
        match &self.what {
            Payload::Event(e) => Some(e),
            _ => None,
        }
    }
}

/// The records among `lines` (other output, e.g. a log line, is skipped), in arrival order.
#[must_use]
pub fn parse(lines: &[String]) -> Vec<Record> {
    let mut records: Vec<Record> = lines.iter().filter_map(|l| serde_json::from_str(l).ok()).collect();
    records.sort_by_key(|r| r.t_us);
    records
}
