//! Writing one run to a directory: `log.csv`, `metrics.json` and the figures. Everything is
//! written into a hidden sibling directory first and moved into place at the end, so a failed
//! run leaves nothing half-written.

use crate::config::OutputOptions;
use crate::figures::FigureSampler;
use crate::log::CsvLog;
use crate::metrics::RunMetrics;
use crate::mission::RunSpec;
use crate::runner::{evaluate, Observer};
use std::fs;
use std::io::{self, BufWriter};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error("metrics: {0}")]
    Json(#[from] serde_json::Error),
}

fn io_at(path: &Path) -> impl FnOnce(io::Error) -> OutputError + '_ {
    move |source| OutputError::Io { path: path.to_path_buf(), source }
}

/// Figures sample every 20 ms whatever the log rate.
const FIGURE_PERIOD_S: f64 = 0.02;

/// One more output of a run beside its log (e.g. an MCAP recording, `swarm sim --mcap`): an
/// observer of every step, finished once after the last.
pub trait Recorder: Observer {
    fn finish(self: Box<Self>) -> io::Result<()>;
}

/// Makes a run's [`Recorder`] from its spec and the staging directory (files created there
/// move into the run's directory with the others).
pub type RecorderFactory<'a> = &'a (dyn Fn(&RunSpec, &Path) -> io::Result<Box<dyn Recorder>> + Sync);

/// Runs `spec` and writes its outputs into `dir` (created if missing; files it already holds
/// with the same names are replaced).
pub fn run_to_dir(
    spec: &RunSpec,
    opts: &OutputOptions,
    dir: &Path,
    title: &str,
) -> Result<RunMetrics, OutputError> {
    run_to_dir_recorded(spec, opts, dir, title, None)
}

/// [`run_to_dir`], with the recorder `recorder` makes fed alongside the log.
pub fn run_to_dir_recorded(
    spec: &RunSpec,
    opts: &OutputOptions,
    dir: &Path,
    title: &str,
    recorder: Option<RecorderFactory<'_>>,
) -> Result<RunMetrics, OutputError> {
    let parent = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    fs::create_dir_all(parent).map_err(io_at(parent))?;
    let name = dir.file_name().map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
    let staging = parent.join(format!(".{name}.partial-{}", std::process::id()));
    let result = write_all(spec, opts, &staging, title, recorder).and_then(|m| {
        fs::create_dir_all(dir).map_err(io_at(dir))?;
        for entry in fs::read_dir(&staging).map_err(io_at(&staging))? {
            let entry = entry.map_err(io_at(&staging))?;
            let to = dir.join(entry.file_name());
            fs::rename(entry.path(), &to).map_err(io_at(&to))?;
        }
        Ok(m)
    });
    let _ = fs::remove_dir_all(&staging);
    result
}

fn write_all(
    spec: &RunSpec,
    opts: &OutputOptions,
    staging: &Path,
    title: &str,
    recorder: Option<RecorderFactory<'_>>,
) -> Result<RunMetrics, OutputError> {
    fs::create_dir_all(staging).map_err(io_at(staging))?;
    let log_path = staging.join("log.csv");
    let file = fs::File::create(&log_path).map_err(io_at(&log_path))?;
    let mut log =
        CsvLog::new(BufWriter::with_capacity(1 << 16, file), opts.log_hz, spec.dt_s, spec.followers() + 1);
    let roles = spec.agents(false).iter().map(|a| a.role).collect();
    let mut figures = FigureSampler::new(roles, (FIGURE_PERIOD_S / spec.dt_s).round() as u64);
    let mut recorder = recorder.map(|make| make(spec, staging)).transpose().map_err(io_at(staging))?;
    let mut observers: Vec<&mut dyn Observer> = vec![&mut log, &mut figures];
    if let Some(r) = recorder.as_mut() {
        observers.push(&mut **r);
    }
    let metrics = evaluate(spec, &mut observers);
    log.finish().map_err(io_at(&log_path))?;
    if let Some(r) = recorder {
        r.finish().map_err(io_at(staging))?;
    }
    let metrics_path = staging.join("metrics.json");
    fs::write(&metrics_path, serde_json::to_string_pretty(&metrics)? + "\n").map_err(io_at(&metrics_path))?;
    for (file, svg) in figures.render(title) {
        let p = staging.join(file);
        fs::write(&p, svg).map_err(io_at(&p))?;
    }
    Ok(metrics)
}
