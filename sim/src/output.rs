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

/// Runs `spec` and writes its outputs into `dir` (created if missing; files it already holds
/// with the same names are replaced).
pub fn run_to_dir(
    spec: &RunSpec,
    opts: &OutputOptions,
    dir: &Path,
    title: &str,
) -> Result<RunMetrics, OutputError> {
    let mut writer = RunWriter::create(spec, opts, dir, title)?;
    let [log, figures] = writer.observers();
    let metrics = evaluate(spec, &mut [log, figures]);
    writer.finish(metrics)
}

/// The outputs of one run being written: the log and the figure sampler observe the run's
/// steps (from the scalar runner or the batched core), [`RunWriter::finish`] writes the
/// metrics and the figures and moves everything into place.
pub struct RunWriter {
    dir: PathBuf,
    staging: PathBuf,
    title: String,
    log_path: PathBuf,
    log: CsvLog<BufWriter<fs::File>>,
    figures: FigureSampler,
}

impl RunWriter {
    /// Opens the staging directory (a hidden sibling of `dir`) and the log in it.
    pub fn create(
        spec: &RunSpec,
        opts: &OutputOptions,
        dir: &Path,
        title: &str,
    ) -> Result<Self, OutputError> {
        let parent = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        fs::create_dir_all(parent).map_err(io_at(parent))?;
        let name = dir.file_name().map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
        let staging = parent.join(format!(".{name}.partial-{}", std::process::id()));
        fs::create_dir_all(&staging).map_err(io_at(&staging))?;
        let log_path = staging.join("log.csv");
        let file = fs::File::create(&log_path).map_err(|e| {
            let _ = fs::remove_dir_all(&staging);
            io_at(&log_path)(e)
        })?;
        let log = CsvLog::new(
            BufWriter::with_capacity(1 << 16, file),
            opts.log_hz,
            spec.dt_s,
            spec.followers() + 1,
        );
        let roles = spec.agents(false).iter().map(|a| a.role).collect();
        let figures = FigureSampler::new(roles, (FIGURE_PERIOD_S / spec.dt_s).round() as u64);
        Ok(Self { dir: dir.to_path_buf(), staging, title: title.to_string(), log_path, log, figures })
    }

    /// The observers every step of the run goes to.
    pub fn observers(&mut self) -> [&mut dyn Observer; 2] {
        [&mut self.log, &mut self.figures]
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
