//! The thread that flies one campaign: `sim::campaign::run::run`, the driver of `swarm
//! campaign`, into a scratch directory (so `samples.csv`, the figures and CAMPAIGN.md are the
//! CLI's byte for byte), read back into memory, the directory removed. Progress goes to the
//! campaign's `watch` channel every [`PROGRESS_SAMPLES`] samples: a send never blocks, and a
//! slow reader only misses intermediate values.

use std::path::Path;
use std::time::Instant;

use sim::campaign::eval::{self, SampleOutcome};
use sim::campaign::run::{self, RunError};
use sim::campaign::{report, Campaign};
use tokio::sync::watch;

use super::{CampaignResults, Campaigns};
use crate::api::campaign_body::{CampaignProgress, CampaignState, CampaignSummary};

/// Samples between two progress messages: a few blocks of eight worlds per thread, so the
/// batched core stays busy while a small campaign still reports more than once.
pub const PROGRESS_SAMPLES: u64 = 32;

/// Flies `campaign` (id `id`) and reports to `tx`; the results go into `store` before the
/// final message, so whoever sees `done` finds them.
pub(super) fn fly(store: &Campaigns, id: u64, campaign: &Campaign, tx: &watch::Sender<CampaignProgress>) {
    let started = Instant::now();
    let dir = store.scratch.join(id.to_string());
    let progress = |done: u64| {
        let elapsed_s = started.elapsed().as_secs_f64();
        let eta_s = (done > 0).then(|| elapsed_s * (campaign.samples - done) as f64 / done as f64);
        tx.send_modify(|p| {
            p.done = done;
            p.elapsed_s = elapsed_s;
            p.eta_s = eta_s;
        });
    };
    // A panic in the flight core must still end the campaign as failed, not leave it running.
    let flown = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        outputs(campaign, &dir, id, store.threads, &progress)
    }));
    if let Err(e) = std::fs::remove_dir_all(&dir) {
        if e.kind() != std::io::ErrorKind::NotFound {
            tracing::warn!(dir = %dir.display(), error = %e, "campaign scratch directory not removed");
        }
    }
    let error = match flown {
        Ok(Ok(results)) => {
            store.finish(id, results);
            None
        }
        Ok(Err(e)) => Some(e.to_string()),
        Err(_) => Some("the flight core panicked (a bug; see the service's log)".to_string()),
    };
    if let Some(e) = &error {
        tracing::error!(campaign = id, error = %e, "campaign failed");
    }
    let elapsed_s = started.elapsed().as_secs_f64();
    tx.send_modify(|p| {
        p.state = if error.is_some() { CampaignState::Failed } else { CampaignState::Done };
        p.elapsed_s = elapsed_s;
        p.eta_s = None;
        p.error = error;
    });
}

/// Runs the CLI's driver into `dir` and reads what it wrote.
fn outputs(
    campaign: &Campaign,
    dir: &Path,
    id: u64,
    threads: usize,
    progress: &dyn Fn(u64),
) -> Result<CampaignResults, RunError> {
    // The driver asks for chunks of `run::CHUNK` samples; they are flown in smaller pieces to
    // report between them. Sample i is the same whatever range it is flown in (counter-based
    // sampling, the batched core equal to the scalar one per world).
    let mut evaluate = |first: u64, count: u64| -> Result<Vec<SampleOutcome>, RunError> {
        let mut out = Vec::with_capacity(count as usize);
        let end = first + count;
        let mut at = first;
        while at < end {
            let n = PROGRESS_SAMPLES.min(end - at);
            out.extend(eval::outcomes(campaign, at, n, threads)?);
            at += n;
            progress(at);
        }
        Ok(out)
    };
    let summary = run::run(campaign, dir, &format!("web campaign {id}"), &mut evaluate, &mut |_, _, _| {})?;
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read_to_string(&path).map_err(|source| RunError::Io { path, source })
    };
    let figures = report::figures(&summary);
    Ok(CampaignResults {
        summary: CampaignSummary::new(&summary, figures.iter().map(|(n, _)| n.clone()).collect()),
        csv: read("samples.csv")?,
        arrow: {
            let path = dir.join("samples.arrow");
            std::fs::read(&path).map_err(|source| RunError::Io { path, source })?
        },
        figures,
        markdown: read("CAMPAIGN.md")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::campaign::CampaignConfig;
    use std::cell::RefCell;

    #[test]
    fn progress_comes_every_few_samples_and_the_pieces_add_up_to_the_cli_file() {
        let text = "samples = 70\nseed = 3\ncontrollers = [\"hinf\", \"ibs\"]\n[mission]\nduration_s = 0.5\n\
            [params]\nmass_factor = { uniform = [0.8, 1.2] }\ndelay_steps = { uniform = [0, 5] }\n";
        let c = CampaignConfig::from_toml(text).expect("parses").validate().expect("valid");
        let base = std::env::temp_dir().join(format!("web-campaign-job-{}", std::process::id()));
        let seen = RefCell::new(Vec::new());
        let results =
            outputs(&c, &base.join("web"), 1, 2, &|done| seen.borrow_mut().push(done)).expect("flies");
        assert_eq!(seen.into_inner(), [32, 64, 70]);
        run::run_local(&c, &base.join("cli"), "cli", 1, &mut |_, _, _| {}).expect("flies");
        let cli = std::fs::read_to_string(base.join("cli/samples.csv")).expect("written");
        std::fs::remove_dir_all(&base).expect("removed");
        assert_eq!(
            results.csv, cli,
            "flown in pieces of 32 on two threads, the same bytes as one chunk on one"
        );
        assert_eq!(results.summary.samples, 70);
    }
}
