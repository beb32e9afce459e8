//! `swarm sim` and `swarm reproduce`.

use anyhow::Context;
use clap::Args;
use sim::config::{Axes, HinfConfig, OutputOptions, RunConfig};
use sim::study;
use std::path::PathBuf;
use std::time::Instant;

/// A usage error (exit 2, nothing written) or a run failure (exit 1).
pub enum Failure {
    Usage(String),
    Run(anyhow::Error),
}

impl From<anyhow::Error> for Failure {
    fn from(e: anyhow::Error) -> Self {
        Failure::Run(e)
    }
}

#[derive(Args)]
pub struct SimArgs {
    /// TOML run configuration; flags override its fields.
    #[arg(long)]
    config: Option<PathBuf>,
    /// path1 | path2 | square | helix | eight
    #[arg(long)]
    scenario: Option<String>,
    /// nominal | disturbed | plus30 | minus30 | leader-only | mass20
    #[arg(long)]
    circumstance: Option<String>,
    /// hinf | ibs | hinf-i | ibs-unprotected, for every vehicle
    #[arg(long)]
    controller: Option<String>,
    /// One controller per vehicle, leader first, comma separated (e.g. hinf,ibs)
    #[arg(long, value_delimiter = ',')]
    vehicle_controllers: Option<Vec<String>>,
    #[arg(long)]
    followers: Option<usize>,
    #[arg(long)]
    duration_s: Option<f64>,
    #[arg(long)]
    dt_s: Option<f64>,
    /// Leader-to-follower communication delay in steps
    #[arg(long)]
    delay_steps: Option<u64>,
    /// The leader publishes every N steps; followers sample-and-hold
    #[arg(long)]
    exchange_every_steps: Option<u64>,
    /// Log rate [Hz]; 1000 logs every step at dt = 1 ms
    #[arg(long)]
    log_hz: Option<f64>,
    /// H-infinity attenuation level (gains redesigned by Theorem 2)
    #[arg(long)]
    gamma: Option<f64>,
    /// Output directory
    #[arg(long, default_value = "out/sim")]
    out: PathBuf,
}

impl SimArgs {
    fn flags(&self) -> RunConfig {
        RunConfig {
            scenario: self.scenario.clone(),
            circumstance: self.circumstance.clone(),
            controller: self.controller.clone(),
            vehicle_controllers: self.vehicle_controllers.clone(),
            followers: self.followers,
            duration_s: self.duration_s,
            dt_s: self.dt_s,
            delay_steps: self.delay_steps,
            exchange_every_steps: self.exchange_every_steps,
            log_hz: self.log_hz,
            hinf: self.gamma.map(|g| HinfConfig { gamma: Some(g), ..Default::default() }),
            ibs: None,
            hinf_i: None,
            wind: None,
            gusts: None,
        }
    }
}

pub fn sim(args: SimArgs) -> Result<(), Failure> {
    let file = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| Failure::Usage(format!("{}: {e}", path.display())))?;
            RunConfig::from_toml(&text).map_err(|e| Failure::Usage(format!("{}: {e}", path.display())))?
        }
        None => RunConfig::default(),
    };
    let (spec, opts) =
        file.overridden_by(args.flags()).resolve().map_err(|e| Failure::Usage(e.to_string()))?;
    let title = format!(
        "{} {} {}",
        spec.scenario.name,
        spec.circumstance,
        spec.controllers.iter().map(|c| c.to_string()).collect::<Vec<_>>().join("/")
    );
    let started = Instant::now();
    let m = sim::output::run_to_dir(&spec, &opts, &args.out, &title)
        .with_context(|| format!("writing {}", args.out.display()))?;
    println!("{title}: {} steps in {:.3} s", m.steps, started.elapsed().as_secs_f64());
    // A metric with nothing sampled (e.g. after the transient of a short run) prints as `-`.
    let (f, e) = (
        |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:.4}")),
        |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:.2e}")),
    );
    println!("leader RMSE {} m (after transient {} m)", f(m.leader_rmse_m), e(m.leader_rmse_after_m));
    println!(
        "formation RMSE {} m (after transient {} m), distance RMSE {} m",
        f(m.formation_rmse_m),
        e(m.formation_rmse_after_m),
        f(m.distance_rmse_m)
    );
    println!("wrote {}/{{log.csv, metrics.json, path3d.svg, yaw.svg, distance.svg}}", args.out.display());
    Ok(())
}

#[derive(Args)]
pub struct ReproduceArgs {
    #[arg(long, default_value = "out/reproduce")]
    out: PathBuf,
    /// Worker threads (default: every core)
    #[arg(long)]
    threads: Option<usize>,
    /// Log rate of each case [Hz]
    #[arg(long, default_value_t = 20.0)]
    log_hz: f64,
}

pub fn reproduce(args: ReproduceArgs) -> Result<(), Failure> {
    if !(args.log_hz.is_finite() && args.log_hz > 0.0) {
        return Err(Failure::Usage(format!("--log-hz must be > 0, got {}", args.log_hz)));
    }
    let threads = args.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let cases = study::matrix();
    let started = Instant::now();
    let progress = |done: usize, total: usize, case: &study::Case| {
        let width = 30;
        let filled = done * width / total;
        eprint!(
            "\r[{}{}] {done:>2}/{total} {:<28}",
            "#".repeat(filled),
            " ".repeat(width - filled),
            case.dir_name()
        );
        if done == total {
            eprintln!();
        }
    };
    let results =
        study::run_matrix(&cases, &args.out, args.log_hz, threads, &progress).context("running the study")?;
    let wall = started.elapsed().as_secs_f64();
    let base = sim::RunSpec::new(
        sim::Scenario::named("path1").map_err(|e| Failure::Run(e.into()))?,
        sim::Circumstance::Nominal,
        sim::ControllerKind::Hinf,
        1,
    )
    .map_err(|e| Failure::Run(e.into()))?;
    let report = study::report(&results, &base, wall);
    let path = args.out.join("REPORT.md");
    std::fs::write(&path, report).with_context(|| format!("writing {}", path.display()))?;
    println!("{} runs in {wall:.2} s on {threads} threads; wrote {}", results.len(), path.display());
    let _ = OutputOptions { log_hz: args.log_hz };
    let _ = Axes::All(0.0);
    Ok(())
}
