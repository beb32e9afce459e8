//! Running a campaign into a directory: samples in chunks, in sample order whatever computes
//! them (threads here, or workers over Zenoh), each row streamed to `samples.csv` as its
//! chunk completes; then the figures and CAMPAIGN.md.

use super::config::{Campaign, CampaignError};
use super::eval::{FlightMetrics, SampleOutcome};
use super::report;
use super::summary::Summary;
use std::fmt::Write as _;
use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Campaign(#[from] CampaignError),
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error("evaluating samples {first}..{end}: {reason}")]
    Evaluate { first: u64, end: u64, reason: String },
}

/// Samples flown per chunk: enough to keep every thread busy, few enough that a chunk's
/// outcomes (a few hundred bytes each) never matter.
pub const CHUNK: u64 = 256;

/// Progress after each chunk: samples done, total, seconds since the start.
pub type Progress<'a> = dyn FnMut(u64, u64, f64) + 'a;

/// The CSV header: the sample index, the drawn values, then per controller its metrics.
pub fn csv_header(c: &Campaign) -> String {
    let mut h = String::from("sample");
    for n in c.param_names() {
        let _ = write!(h, ",{n}");
    }
    for k in &c.controllers {
        for m in ["rmse_after_m", "peak_after_m", "recovery_s", "min_separation_m", "finite", "success"] {
            let _ = write!(h, ",{k}.{m}");
        }
    }
    h
}

/// One CSV row; floats in Rust's shortest round-trip form, so the file is exact.
pub fn csv_row(o: &SampleOutcome, summary: &Summary) -> String {
    let mut r = o.sample.to_string();
    for v in &o.values {
        let _ = write!(r, ",{v}");
    }
    for f in &o.flights {
        let FlightMetrics { rmse_m, peak_m, recovery_s, min_separation_m, finite } = *f;
        let _ =
            write!(r, ",{rmse_m},{peak_m},{recovery_s},{min_separation_m},{finite},{}", summary.succeeded(f));
    }
    r
}

/// Runs the campaign: `evaluate(first, count)` flies samples `first .. first + count` and
/// returns them in order. Writes `samples.csv`, the figures and CAMPAIGN.md into `out`.
pub fn run(
    campaign: &Campaign,
    out: &Path,
    title: &str,
    evaluate: &mut dyn FnMut(u64, u64) -> Result<Vec<SampleOutcome>, RunError>,
    progress: &mut Progress<'_>,
) -> Result<Summary, RunError> {
    let io_at = |path: &Path| {
        let path = path.to_path_buf();
        move |source| RunError::Io { path, source }
    };
    fs::create_dir_all(out).map_err(io_at(out))?;
    let csv_path = out.join("samples.csv");
    let mut csv = BufWriter::new(fs::File::create(&csv_path).map_err(io_at(&csv_path))?);
    writeln!(csv, "{}", csv_header(campaign)).map_err(io_at(&csv_path))?;
    let mut summary = Summary::new(campaign);
    let started = Instant::now();
    let mut first = 0;
    while first < campaign.samples {
        let count = CHUNK.min(campaign.samples - first);
        let outcomes = evaluate(first, count)?;
        let in_order = outcomes.len() as u64 == count
            && outcomes
                .iter()
                .zip(first..)
                .all(|(o, i)| o.sample == i && o.flights.len() == campaign.controllers.len());
        if !in_order {
            return Err(RunError::Evaluate {
                first,
                end: first + count,
                reason: "samples missing or out of order".into(),
            });
        }
        for o in &outcomes {
            writeln!(csv, "{}", csv_row(o, &summary)).map_err(io_at(&csv_path))?;
            summary.add(o);
        }
        first += count;
        progress(first, campaign.samples, started.elapsed().as_secs_f64());
    }
    csv.flush().map_err(io_at(&csv_path))?;
    for (name, svg) in report::figures(&summary) {
        let p = out.join(name);
        fs::write(&p, svg).map_err(io_at(&p))?;
    }
    let text = campaign.config.to_toml()?;
    let md = report::markdown(&summary, title, started.elapsed().as_secs_f64(), &text);
    let p = out.join("CAMPAIGN.md");
    fs::write(&p, md).map_err(io_at(&p))?;
    Ok(summary)
}

/// [`run`] on this machine's threads.
pub fn run_local(
    campaign: &Campaign,
    out: &Path,
    title: &str,
    threads: usize,
    progress: &mut Progress<'_>,
) -> Result<Summary, RunError> {
    let mut local = |first, count| Ok(super::eval::outcomes(campaign, first, count, threads)?);
    run(campaign, out, title, &mut local, progress)
}

/// A progress line for stderr: a bar, the count, elapsed time and the estimated time left.
pub fn progress_line(done: u64, total: u64, elapsed_s: f64) -> String {
    let width = 30;
    let filled = (done * width / total.max(1)) as usize;
    let eta = if done > 0 { elapsed_s * (total - done) as f64 / done as f64 } else { f64::NAN };
    format!(
        "[{}{}] {done}/{total} samples, {elapsed_s:.0} s elapsed, ETA {eta:.0} s",
        "#".repeat(filled),
        " ".repeat(width as usize - filled)
    )
}
