//! The recorder: every mission this service sees, to an MCAP file in a directory under a byte
//! budget. [`library`] decides (which file opens, closes, is deleted); [`task`] is the thread
//! that owns the files and carries the decisions out; [`seal`] makes a valid file of one still
//! being written (served while its mission flies) or cut short by a crash.

pub mod library;
#[cfg(feature = "session")]
pub mod mcap_file;
pub mod seal;
pub mod task;

pub use task::{start, Belongs, MissionFile, Opener, RecordOptions, RecorderHandle, Served};

use wire::keys::Key;
use wire::{decode, AgentState, Assignment, ClockTick, Event, EventKind, Lifecycle, TickAck};

use crate::tap::RawSample;

/// Which mission a sample is part of, by its key and the mission number its payload carries.
/// Mission 0 (idle heartbeats) is none; an e-stop is every mission's.
#[must_use]
pub fn belongs(sample: &RawSample) -> Belongs {
    let Ok(key) = sample.key.parse::<Key>() else { return Belongs::None };
    let p = &sample.payload[..];
    let mission = match key {
        Key::State { .. } => decode::<AgentState>(p).map(|s| s.mission).ok(),
        Key::Assignment { .. } => decode::<Assignment>(p).map(|a| a.mission).ok(),
        Key::Ack { .. } => decode::<TickAck>(p).map(|a| a.mission).ok(),
        Key::Clock { .. } => decode::<ClockTick>(p).map(|c| c.mission).ok(),
        Key::Event { .. } | Key::AgentEvent { .. } => {
            let Ok(e) = decode::<Event>(p) else { return Belongs::None };
            let over = matches!(
                e.kind,
                EventKind::Completed { .. }
                    | EventKind::MissionState(Lifecycle::Completed | Lifecycle::Aborted)
            );
            return if e.mission == 0 { Belongs::None } else { Belongs::Mission(e.mission, over) };
        }
        Key::EStop { .. } => return Belongs::All,
        // A command's journal goes with the mission its reply names (a Start's `Accepted`).
        Key::Journal { .. } => decode::<wire::CommandJournal>(p).ok().and_then(|j| match j.reply {
            wire::MissionReply::Accepted { mission, .. }
            | wire::MissionReply::Stopped { mission }
            | wire::MissionReply::Reformed { mission, .. } => Some(mission),
            wire::MissionReply::Status(_) | wire::MissionReply::Refused { .. } => None,
        }),
        // A beacon is a thinned copy of a state the recording has whole.
        Key::Beacon { .. }
        | Key::History { .. }
        | Key::Current { .. }
        | Key::Command { .. }
        | Key::AgentPresence { .. }
        | Key::CoordinatorPresence { .. } => None,
    };
    match mission {
        Some(m) if m != 0 => Belongs::Mission(m, false),
        _ => Belongs::None,
    }
}
