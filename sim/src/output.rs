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
    let mut writer = RunWriter::create(spec, opts, dir, title, recorder)?;
    let metrics = evaluate(spec, &mut writer.observers());
    writer.finish(metrics)
}

/// The outputs of one run being written: the log, the figure sampler and an optional
/// [`Recorder`] observe the run's steps (from the scalar runner or the batched core),
/// [`RunWriter::finish`] writes the metrics and the figures and moves everything into place.
pub struct RunWriter {
    dir: PathBuf,
    staging: PathBuf,
    title: String,
    log_path: PathBuf,
    log: CsvLog<BufWriter<fs::File>>,
    figures: FigureSampler,
    recorder: Option<Box<dyn Recorder>>,
}

impl RunWriter {
    /// Opens the staging directory (a hidden sibling of `dir`) and the log in it.
    pub fn create(
        spec: &RunSpec,
        opts: &OutputOptions,
        dir: &Path,
        title: &str,
        recorder: Option<RecorderFactory<'_>>,
    ) -> Result<Self, OutputError> {
        let parent = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        fs::create_dir_all(parent).map_err(io_at(parent))?;
        let name = dir.file_name().map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
        let staging = parent.join(format!(".{name}.partial-{}", std::process::id()));
        fs::create_dir_all(&staging).map_err(io_at(&staging))?;
        let cleanup = |e: OutputError| {
            let _ = fs::remove_dir_all(&staging);
            e
        };
        let log_path = staging.join("log.csv");
        let file = fs::File::create(&log_path).map_err(|e| cleanup(io_at(&log_path)(e)))?;
        let log = CsvLog::new(
            BufWriter::with_capacity(1 << 16, file),
            opts.log_hz,
            spec.dt_s,
            spec.followers() + 1,
        );
        let roles = spec.agents(false).iter().map(|a| a.role).collect();
        let figures = FigureSampler::new(roles, (FIGURE_PERIOD_S / spec.dt_s).round() as u64);
        let recorder =
            recorder.map(|make| make(spec, &staging)).transpose().map_err(|e| cleanup(io_at(&staging)(e)))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            staging,
            title: title.to_string(),
            log_path,
            log,
            figures,
            recorder,
        })
    }

    /// The observers every step of the run goes to.
    pub fn observers(&mut self) -> Vec<&mut dyn Observer> {
        let mut all: Vec<&mut dyn Observer> = vec![&mut self.log, &mut self.figures];
        if let Some(r) = self.recorder.as_mut() {
            all.push(&mut **r);
        }
        all
    }

    /// Writes `metrics` and the figures, and moves the outputs into the run's directory.
    pub fn finish(self, metrics: RunMetrics) -> Result<RunMetrics, OutputError> {
        let (staging, dir) = (self.staging.clone(), self.dir.clone());
        let result = self.write(metrics).and_then(|m| {
            fs::create_dir_all(&dir).map_err(io_at(&dir))?;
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

    fn write(self, metrics: RunMetrics) -> Result<RunMetrics, OutputError> {
        self.log.finish().map_err(io_at(&self.log_path))?;
        if let Some(r) = self.recorder {
            r.finish().map_err(io_at(&self.staging))?;
        }
        let metrics_path = self.staging.join("metrics.json");
        fs::write(&metrics_path, serde_json::to_string_pretty(&metrics)? + "\n")
            .map_err(io_at(&metrics_path))?;
        for (file, svg) in self.figures.render(&self.title) {
            let p = self.staging.join(file);
            fs::write(&p, svg).map_err(io_at(&p))?;
        }
        Ok(metrics)
    }
}
