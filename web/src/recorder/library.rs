//! [`Library`]: the recordings in the directory, open and finished, and the decisions about
//! them, without I/O: which mission gets a new file, which file is closed (its mission is over,
//! has gone quiet, or makes room for another), and which is given up for the disk budget.
//! The recorder thread carries the decisions out; time is an argument.
//!
//! The budget: the files' bytes together stay under `max_bytes`. When they reach it the oldest
//! finished recordings are deleted first; if the open ones alone still exceed it, the oldest
//! open recording is finished early (kept, and its mission recorded no further). Sizes are
//! re-read once per recorder tick, so the cap is overshot by at most one tick of writing.

use std::collections::BTreeSet;

/// Recordings open at once (the telemetry's mission bound); a further mission closes the one
/// that has been quiet longest.
pub const MAX_OPEN: usize = crate::telemetry::state::MAX_MISSIONS;
/// A mission's recording stays open this long after its `Completed` or `Aborted` event, for the
/// landing states and last events (s).
pub const LINGER_S: f64 = 5.0;
/// A recording without a sample for this long is closed (s): its mission was lost or the
/// service lost the swarm; a later sample opens a new file.
pub const IDLE_S: f64 = 60.0;
/// Smallest budget accepted (bytes): a few seconds of a large swarm.
pub const MIN_BUDGET_BYTES: u64 = 1 << 20;
/// Missions remembered as given up for the budget, so their later samples are not recorded.
const MAX_STOPPED: usize = 1024;

/// File name of the recording of `mission` started at `started_unix_ms`.
#[must_use]
pub fn file_name(mission: u64, started_unix_ms: u64) -> String {
    format!("mission-{mission}-{started_unix_ms}.mcap")
}

/// `(mission, started_unix_ms)` of a name [`file_name`] made; other files are not ours.
#[must_use]
pub fn parse_name(name: &str) -> Option<(u64, u64)> {
    let (mission, started) = name.strip_prefix("mission-")?.strip_suffix(".mcap")?.split_once('-')?;
    let number = |s: &str| s.bytes().all(|b| b.is_ascii_digit()).then(|| s.parse().ok()).flatten();
    Some((number(mission)?, number(started)?))
}

/// One recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    pub mission: u64,
    pub started_unix_ms: u64,
    pub bytes: u64,
    /// Still being written.
    pub open: bool,
    /// Mission time of the last sample (monotonic seconds of the recorder's clock).
    last_sample_s: f64,
    /// When its mission was seen to be over.
    finished_at_s: Option<f64>,
}

impl Entry {
    #[must_use]
    pub fn file_name(&self) -> String {
        file_name(self.mission, self.started_unix_ms)
    }
}

/// What the recorder must do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Action {
    /// Create the file of `mission` (named by [`file_name`]).
    Open { mission: u64, started_unix_ms: u64 },
    /// Finish the open file of `mission` (summary and footer).
    Close { mission: u64 },
    /// Delete this finished file.
    Delete { mission: u64, started_unix_ms: u64 },
}

/// Every recording in the directory, oldest first.
#[derive(Debug)]
pub struct Library {
    max_bytes: u64,
    entries: Vec<Entry>,
    stopped: BTreeSet<u64>,
}

impl Library {
    /// A library holding the finished files found in the directory: `(mission, started, bytes)`.
    #[must_use]
    pub fn new(max_bytes: u64, found: impl IntoIterator<Item = (u64, u64, u64)>) -> Self {
        let mut entries: Vec<Entry> = found
            .into_iter()
            .map(|(mission, started_unix_ms, bytes)| Entry {
                mission,
                started_unix_ms,
                bytes,
                open: false,
                last_sample_s: 0.0,
                finished_at_s: None,
            })
            .collect();
        entries.sort_by_key(|e| (e.started_unix_ms, e.mission));
        Self { max_bytes, entries, stopped: BTreeSet::new() }
    }

    #[must_use]
    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// Bytes of every recording together.
    #[must_use]
    pub fn total_bytes(&self) -> u64 {
        self.entries.iter().map(|e| e.bytes).sum()
    }

    /// The newest recording of `mission`.
    #[must_use]
    pub fn newest(&self, mission: u64) -> Option<&Entry> {
        self.entries.iter().rev().find(|e| e.mission == mission)
    }

    fn open_entry(&mut self, mission: u64) -> Option<&mut Entry> {
        self.entries.iter_mut().find(|e| e.open && e.mission == mission)
    }

    /// A sample of `mission` arrived at `now_s` (`unix_ms` the wall clock then). Returns what to
    /// do before writing it, and whether to write it at all.
    pub fn on_sample(&mut self, mission: u64, now_s: f64, unix_ms: u64) -> (Vec<Action>, bool) {
        if mission == 0 || self.stopped.contains(&mission) {
            return (Vec::new(), false);
        }
        if let Some(e) = self.open_entry(mission) {
            e.last_sample_s = now_s;
            return (Vec::new(), true);
        }
        let mut actions = Vec::new();
        let open: Vec<&Entry> = self.entries.iter().filter(|e| e.open).collect();
        if open.len() >= MAX_OPEN {
            if let Some(quiet) = open.iter().min_by(|a, b| a.last_sample_s.total_cmp(&b.last_sample_s)) {
                let quiet = quiet.mission;
                actions.push(self.close(quiet));
            }
        }
        // Two files of one mission in one millisecond would share a name.
        let started_unix_ms = self.entries.last().map_or(unix_ms, |e| unix_ms.max(e.started_unix_ms + 1));
        self.entries.push(Entry {
            mission,
            started_unix_ms,
            bytes: 0,
            open: true,
            last_sample_s: now_s,
            finished_at_s: None,
        });
        actions.push(Action::Open { mission, started_unix_ms });
        (actions, true)
    }

    /// The mission's `Completed` or `Aborted` event arrived.
    pub fn on_finished(&mut self, mission: u64, now_s: f64) {
        if let Some(e) = self.open_entry(mission) {
            e.finished_at_s.get_or_insert(now_s);
        }
    }

    fn close(&mut self, mission: u64) -> Action {
        if let Some(e) = self.open_entry(mission) {
            e.open = false;
        }
        Action::Close { mission }
    }

    /// The file of a recording could not be created: it is not one.
    pub fn forget(&mut self, mission: u64, started_unix_ms: u64) {
        self.entries.retain(|e| !(e.mission == mission && e.started_unix_ms == started_unix_ms));
    }

    /// The size of the open file of `mission` now.
    pub fn on_size(&mut self, mission: u64, bytes: u64) {
        if let Some(e) = self.open_entry(mission) {
            e.bytes = bytes;
        }
    }

    /// The size of a file just finished (summary included).
    pub fn on_closed(&mut self, mission: u64, started_unix_ms: u64, bytes: u64) {
        if let Some(e) =
            self.entries.iter_mut().find(|e| e.mission == mission && e.started_unix_ms == started_unix_ms)
        {
            e.bytes = bytes;
        }
    }

    /// The periodic check: recordings whose mission is over or quiet are closed, then the
    /// budget is enforced.
    pub fn on_tick(&mut self, now_s: f64) -> Vec<Action> {
        let due: Vec<u64> = self
            .entries
            .iter()
            .filter(|e| {
                e.open
                    && (e.finished_at_s.is_some_and(|f| now_s - f >= LINGER_S)
                        || now_s - e.last_sample_s >= IDLE_S)
            })
            .map(|e| e.mission)
            .collect();
        let mut actions: Vec<Action> = due.into_iter().map(|m| self.close(m)).collect();
        actions.extend(self.enforce_budget());
        actions
    }

    /// Deletes the oldest finished recordings, then finishes the oldest open ones early, until
    /// the total is under the budget. The newest recording is never deleted.
    pub fn enforce_budget(&mut self) -> Vec<Action> {
        let mut actions = Vec::new();
        while self.total_bytes() > self.max_bytes {
            let newest = self.entries.len().saturating_sub(1);
            if let Some(i) = self.entries.iter().take(newest).position(|e| !e.open) {
                let e = self.entries.remove(i);
                actions.push(Action::Delete { mission: e.mission, started_unix_ms: e.started_unix_ms });
            } else if let Some(mission) = self.entries.iter().find(|e| e.open).map(|e| e.mission) {
                if self.stopped.len() >= MAX_STOPPED {
                    self.stopped.pop_first();
                }
                self.stopped.insert(mission);
                tracing::warn!(mission, "recording finished early: the disk budget is full");
                actions.push(self.close(mission));
            } else {
                break;
            }
        }
        actions
    }

    /// Closes every open recording (shutdown).
    pub fn close_all(&mut self) -> Vec<Action> {
        let open: Vec<u64> = self.entries.iter().filter(|e| e.open).map(|e| e.mission).collect();
        open.into_iter().map(|m| self.close(m)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_foreign_files_are_not_ours() {
        assert_eq!(parse_name(&file_name(7, 1_700_000_000_123)), Some((7, 1_700_000_000_123)));
        for foreign in
            ["notes.txt", "mission-7.mcap", "mission--1.mcap", "mission-7-1.mcap.tmp", "mission-a-1.mcap"]
        {
            assert_eq!(parse_name(foreign), None, "{foreign}");
        }
    }

    #[test]
    fn the_first_sample_of_a_mission_opens_its_file_and_mission_zero_is_not_one() {
        let mut lib = Library::new(1 << 30, []);
        assert_eq!(lib.on_sample(0, 0.0, 100), (vec![], false));
        assert_eq!(
            lib.on_sample(3, 0.0, 100),
            (vec![Action::Open { mission: 3, started_unix_ms: 100 }], true)
        );
        assert_eq!(lib.on_sample(3, 0.1, 200), (vec![], true));
        assert_eq!(lib.newest(3).map(|e| e.open), Some(true));
    }

    #[test]
    fn a_finished_mission_closes_after_the_linger_and_a_quiet_one_after_idle() {
        let mut lib = Library::new(1 << 30, []);
        lib.on_sample(1, 0.0, 1);
        lib.on_sample(2, 0.0, 2);
        lib.on_finished(1, 10.0);
        lib.on_sample(2, 10.0, 3);
        assert_eq!(lib.on_tick(10.0 + LINGER_S - 0.1), vec![]);
        assert_eq!(lib.on_tick(10.0 + LINGER_S), vec![Action::Close { mission: 1 }]);
        assert_eq!(lib.on_tick(10.0 + IDLE_S), vec![Action::Close { mission: 2 }]);
        // A later sample of mission 1 is a new recording, with a later name.
        let (actions, write) = lib.on_sample(1, 100.0, 50);
        assert!(write);
        assert_eq!(actions, vec![Action::Open { mission: 1, started_unix_ms: 50 }]);
    }

    #[test]
    fn beyond_max_open_the_quietest_recording_makes_room() {
        let mut lib = Library::new(1 << 30, []);
        for m in 1..=MAX_OPEN as u64 {
            lib.on_sample(m, m as f64, m);
        }
        lib.on_sample(1, 100.0, 200);
        let (actions, _) = lib.on_sample(99, 101.0, 300);
        assert_eq!(actions[0], Action::Close { mission: 2 });
        assert_eq!(lib.entries().iter().filter(|e| e.open).count(), MAX_OPEN);
    }

    #[test]
    fn the_budget_deletes_the_oldest_finished_recordings_first() {
        let mut lib = Library::new(1000, [(1, 10, 400), (2, 20, 400)]);
        lib.on_sample(3, 0.0, 30);
        lib.on_size(3, 100);
        assert_eq!(lib.enforce_budget(), vec![]);
        lib.on_size(3, 300);
        assert_eq!(lib.enforce_budget(), vec![Action::Delete { mission: 1, started_unix_ms: 10 }]);
        lib.on_size(3, 700);
        assert_eq!(lib.enforce_budget(), vec![Action::Delete { mission: 2, started_unix_ms: 20 }]);
        assert_eq!(lib.total_bytes(), 700);
    }

    #[test]
    fn an_open_recording_alone_over_budget_is_finished_early_and_kept() {
        let mut lib = Library::new(1000, []);
        lib.on_sample(5, 0.0, 1);
        lib.on_size(5, 1200);
        assert_eq!(lib.enforce_budget(), vec![Action::Close { mission: 5 }]);
        assert_eq!(lib.newest(5).map(|e| e.open), Some(false), "kept, finished");
        assert_eq!(lib.on_sample(5, 1.0, 2), (vec![], false), "given up for the budget");
        assert_eq!(lib.enforce_budget(), vec![], "the newest recording is never deleted");
    }
}
