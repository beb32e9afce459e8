//! Robustness campaigns started over the API (`POST /api/campaigns`): validated by
//! `sim::campaign`'s own rules (the handler, [`crate::api::campaigns`]), flown on a thread of
//! their own (never on the async runtime, [`job`]) by the same driver as `swarm campaign`,
//! their progress in a `watch` channel (only the latest kept, nobody waits), their results in
//! memory.
//!
//! Bounded: at most [`MAX_RUNNING`] campaign flies at a time (another is refused with 409),
//! and the [`MAX_KEPT`] newest are kept (a finished one goes when a new one comes beyond that).
//! A kept campaign holds its CSV (about 0.6 kB a sample for the shipped `campaign.toml`, at
//! most about 1.5 kB with every one of the 31 parameters and 8 controllers: 15 MB for
//! [`MAX_SAMPLES`]), its figures and summary: at worst about 120 MB for all of them.
//!
//! A std `Mutex` is right here (as in [`crate::registry`]): every critical section is a map
//! lookup or insert, never held across an `.await` or while flying.

pub mod job;

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};

use sim::campaign::Campaign;
use tokio::sync::watch;

use crate::api::campaign_body::{CampaignProgress, CampaignState, CampaignSummary};

/// The most samples a campaign started over the API may ask for (`swarm campaign` takes up
/// to `sim::campaign::config::MAX_SAMPLES`).
pub const MAX_SAMPLES: u64 = 10_000;
/// The most agent-steps (samples x controllers x vehicles x steps) one campaign may fly:
/// 10,000 samples of the shipped `campaign.toml` (three controllers, two vehicles, 160 s at
/// 1 kHz) are 9.6e9, about a quarter of an hour on this repository's 2-core machine.
pub const MAX_AGENT_STEPS: u64 = 10_000_000_000;
/// Campaigns flying at once; each takes every core it is given.
pub const MAX_RUNNING: usize = 1;
/// Campaigns kept (running or finished), the oldest finished one dropped first.
pub const MAX_KEPT: usize = 8;

/// A finished campaign's outputs, as `swarm campaign` writes them.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignResults {
    pub summary: CampaignSummary,
    /// `samples.csv`, byte for byte.
    pub csv: String,
    /// `samples.arrow` (the same table as an Arrow IPC file), byte for byte.
    pub arrow: Vec<u8>,
    /// `(file name, svg)`, from `sim::campaign::report::figures`.
    pub figures: Vec<(String, String)>,
    /// `CAMPAIGN.md`.
    pub markdown: String,
}

struct Entry {
    progress: watch::Receiver<CampaignProgress>,
    results: Option<Arc<CampaignResults>>,
}

#[derive(Default)]
struct Inner {
    next_id: u64,
    entries: BTreeMap<u64, Entry>,
}

/// Why a campaign was not started.
#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error("campaign {0} is running; at most {MAX_RUNNING} at a time")]
    Busy(u64),
    #[error("cannot start the campaign thread: {0}")]
    Thread(std::io::Error),
}

/// The campaigns of this service; cheap to clone (the flying thread holds a clone).
#[derive(Clone)]
pub struct Campaigns {
    inner: Arc<Mutex<Inner>>,
    /// Threads a campaign flies on.
    threads: usize,
    /// Where `sim`'s driver writes a campaign's files before they are read into memory.
    scratch: PathBuf,
}

impl Default for Campaigns {
    /// Every core but one (left to the service's own tasks), at least one; scratch files under
    /// the system's temporary directory.
    fn default() -> Self {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let scratch = std::env::temp_dir().join(format!("swarm-web-campaigns-{}", std::process::id()));
        Self::new(cores.saturating_sub(1).max(1), scratch)
    }
}

impl Campaigns {
    #[must_use]
    pub fn new(threads: usize, scratch: PathBuf) -> Self {
        Self { inner: Arc::default(), threads: threads.max(1), scratch }
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // Every critical section is a single insert, update or removal: a panic inside one
        // cannot leave the map half-updated, so a poisoned lock is still consistent.
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Starts flying `campaign` on its own thread; its id. Refused while [`MAX_RUNNING`] fly.
    pub fn start(&self, campaign: Campaign) -> Result<u64, StartError> {
        let controllers: Vec<String> = campaign.controllers.iter().map(ToString::to_string).collect();
        let (tx, id) = {
            let mut inner = self.lock();
            let running: Vec<u64> = inner
                .entries
                .iter()
                .filter(|(_, e)| e.progress.borrow().state == CampaignState::Running)
                .map(|(id, _)| *id)
                .collect();
            if running.len() >= MAX_RUNNING {
                return Err(StartError::Busy(running[0]));
            }
            inner.next_id += 1;
            let id = inner.next_id;
            let (tx, rx) = watch::channel(CampaignProgress {
                id,
                state: CampaignState::Running,
                done: 0,
                total: campaign.samples,
                controllers,
                elapsed_s: 0.0,
                eta_s: None,
                error: None,
            });
            inner.entries.insert(id, Entry { progress: rx, results: None });
            while inner.entries.len() > MAX_KEPT {
                let oldest = inner
                    .entries
                    .iter()
                    .find(|(_, e)| e.progress.borrow().state != CampaignState::Running)
                    .map(|(id, _)| *id);
                match oldest {
                    Some(old) => inner.entries.remove(&old),
                    None => break,
                };
            }
            (tx, id)
        };
        let this = self.clone();
        let spawned = std::thread::Builder::new()
            .name(format!("campaign-{id}"))
            .spawn(move || job::fly(&this, id, &campaign, &tx));
        if let Err(e) = spawned {
            self.lock().entries.remove(&id);
            return Err(StartError::Thread(e));
        }
        Ok(id)
    }

    /// A receiver of the campaign's progress (its latest value at once).
    #[must_use]
    pub fn progress(&self, id: u64) -> Option<watch::Receiver<CampaignProgress>> {
        self.lock().entries.get(&id).map(|e| e.progress.clone())
    }

    /// Every kept campaign's progress, oldest first.
    #[must_use]
    pub fn list(&self) -> Vec<CampaignProgress> {
        self.lock().entries.values().map(|e| e.progress.borrow().clone()).collect()
    }

    /// The campaign's progress and, once done, its results.
    #[must_use]
    pub fn get(&self, id: u64) -> Option<(CampaignProgress, Option<Arc<CampaignResults>>)> {
        self.lock().entries.get(&id).map(|e| (e.progress.borrow().clone(), e.results.clone()))
    }

    /// Keeps the results of a campaign that is still kept.
    fn finish(&self, id: u64, results: CampaignResults) {
        if let Some(e) = self.lock().entries.get_mut(&id) {
            e.results = Some(Arc::new(results));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::campaign::CampaignConfig;

    /// One sample of a 10 ms flight: nothing to measure, but a campaign all the same.
    fn tiny() -> Campaign {
        let text = "samples = 1\ncontrollers = [\"hinf\"]\n[mission]\nduration_s = 0.01\n";
        CampaignConfig::from_toml(text).expect("parses").validate().expect("valid")
    }

    #[tokio::test]
    async fn the_newest_campaigns_are_kept_and_the_oldest_finished_one_goes() {
        let dir = std::env::temp_dir().join(format!("web-campaigns-unit-{}", std::process::id()));
        let store = Campaigns::new(1, dir.clone());
        for _ in 0..=MAX_KEPT {
            let id = store.start(tiny()).expect("nothing else runs");
            let mut rx = store.progress(id).expect("kept");
            let last =
                rx.wait_for(|p| p.state != CampaignState::Running).await.expect("a final state").clone();
            assert_eq!((last.state, last.done, last.total), (CampaignState::Done, 1, 1), "{last:?}");
            let (_, results) = store.get(id).expect("kept");
            assert_eq!(results.expect("done").csv.lines().count(), 2, "a header and one sample");
        }
        let ids: Vec<u64> = store.list().iter().map(|p| p.id).collect();
        assert_eq!(ids, (2..=MAX_KEPT as u64 + 1).collect::<Vec<_>>());
        assert!(store.get(1).is_none());
        assert!(!dir.join("1").exists(), "the scratch files are removed");
    }
}
