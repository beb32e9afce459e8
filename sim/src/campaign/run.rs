//! Running a campaign into a directory: samples in chunks, in sample order whatever computes
//! them (threads here, or workers over Zenoh), each row streamed to `samples.csv` and each
//! chunk to `samples.arrow` (one Arrow record batch) as it completes; then the figures and
//! CAMPAIGN.md.

use super::arrow::{ArrowWriter, Column, ColumnType};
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
        for m in METRICS {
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

/// The metrics of each controller, in the CSV's order (the last two are booleans).
const METRICS: [&str; 6] =
    ["rmse_after_m", "peak_after_m", "recovery_s", "min_separation_m", "finite", "success"];

/// The Arrow schema: the CSV's columns and names, `sample` as UInt64, the drawn values and
/// the float metrics as Float64, `finite` and `success` as Bool.
pub fn arrow_fields(c: &Campaign) -> Vec<(String, ColumnType)> {
    let mut f = vec![("sample".to_string(), ColumnType::UInt64)];
    f.extend(c.param_names().into_iter().map(|n| (n.to_string(), ColumnType::Float64)));
    for k in &c.controllers {
        for (i, m) in METRICS.iter().enumerate() {
            f.push((format!("{k}.{m}"), if i < 4 { ColumnType::Float64 } else { ColumnType::Bool }));
        }
    }
    f
}

/// One chunk as Arrow columns, in [`arrow_fields`]' order.
pub fn arrow_columns(outcomes: &[SampleOutcome], summary: &Summary) -> Vec<Column> {
    let params = outcomes.first().map_or(0, |o| o.values.len());
    let controllers = outcomes.first().map_or(0, |o| o.flights.len());
    let mut cols = vec![Column::UInt64(outcomes.iter().map(|o| o.sample).collect())];
    cols.extend((0..params).map(|p| Column::Float64(outcomes.iter().map(|o| o.values[p]).collect())));
    for k in 0..controllers {
        let f = |get: fn(&FlightMetrics) -> f64| {
            Column::Float64(outcomes.iter().map(|o| get(&o.flights[k])).collect())
        };
        cols.extend([f(|m| m.rmse_m), f(|m| m.peak_m), f(|m| m.recovery_s), f(|m| m.min_separation_m)]);
        cols.push(Column::Bool(outcomes.iter().map(|o| o.flights[k].finite).collect()));
        cols.push(Column::Bool(outcomes.iter().map(|o| summary.succeeded(&o.flights[k])).collect()));
    }
    cols
}

/// Runs the campaign: `evaluate(first, count)` flies samples `first .. first + count` and
/// returns them in order. Writes `samples.csv`, `samples.arrow`, the figures and CAMPAIGN.md
/// into `out`.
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
    let arrow_path = out.join("samples.arrow");
    let arrow_file = BufWriter::new(fs::File::create(&arrow_path).map_err(io_at(&arrow_path))?);
    let mut arrow = ArrowWriter::new(arrow_file, arrow_fields(campaign)).map_err(io_at(&arrow_path))?;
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
        arrow.batch(&arrow_columns(&outcomes, &summary)).map_err(io_at(&arrow_path))?;
        for o in &outcomes {
            writeln!(csv, "{}", csv_row(o, &summary)).map_err(io_at(&csv_path))?;
            summary.add(o);
        }
        first += count;
        progress(first, campaign.samples, started.elapsed().as_secs_f64());
    }
    csv.flush().map_err(io_at(&csv_path))?;
    arrow.finish().map_err(io_at(&arrow_path))?;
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
