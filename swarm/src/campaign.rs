//! `swarm campaign`: a robustness campaign from a TOML file (`sim::campaign`), flown on this
//! machine's threads or farmed to `swarm worker`s over Zenoh (`--connect`).

use crate::offline::Failure;
use anyhow::Context;
use clap::Args;
use sim::campaign::run::{progress_line, run_local};
use sim::campaign::{Campaign, CampaignConfig};
use std::io::Write as _;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct CampaignArgs {
    /// Campaign file (see campaign.toml); the flags below override its fields.
    #[arg(long)]
    config: PathBuf,
    /// Number of sampled worlds.
    #[arg(long)]
    samples: Option<u64>,
    /// Seed of the counter-based sampler (sample i is the same on any machine).
    #[arg(long)]
    seed: Option<u64>,
    /// Output directory: samples.csv, samples.arrow, CAMPAIGN.md, SVG figures.
    #[arg(long, default_value = "out/campaign")]
    out: PathBuf,
    /// Worker threads on this machine (default: every core).
    #[arg(long)]
    threads: Option<usize>,
    /// Farm the samples to `swarm worker`s through this Zenoh endpoint (a router) instead.
    #[arg(long)]
    connect: Vec<String>,
    /// Deployment prefix of the workers (with --connect).
    #[arg(long, default_value = "campaign")]
    prefix: wire::Prefix,
    /// Samples per task sent to a worker (with --connect; 1 to 4096).
    #[arg(long, default_value_t = 16, value_parser = clap::value_parser!(u32).range(1..=4096))]
    task_samples: u32,
}

/// Reads, overrides and validates the campaign: any failure is a usage error (exit 2).
pub fn load(path: &Path, samples: Option<u64>, seed: Option<u64>) -> Result<Campaign, Failure> {
    let text =
        std::fs::read_to_string(path).map_err(|e| Failure::Usage(format!("{}: {e}", path.display())))?;
    let mut cfg =
        CampaignConfig::from_toml(&text).map_err(|e| Failure::Usage(format!("{}: {e}", path.display())))?;
    cfg.samples = samples.or(cfg.samples);
    cfg.seed = seed.or(cfg.seed);
    cfg.validate().map_err(|e| Failure::Usage(format!("{}: {e}", path.display())))
}

pub fn threads(asked: Option<usize>) -> usize {
    asked.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1)
}

/// Progress on stderr, one line redrawn in place.
pub fn progress(done: u64, total: u64, elapsed_s: f64) {
    let mut err = std::io::stderr();
    let _ = write!(err, "\r{}", progress_line(done, total, elapsed_s));
    if done == total {
        let _ = writeln!(err);
    }
}

pub fn campaign(args: CampaignArgs) -> Result<(), Failure> {
    let c = load(&args.config, args.samples, args.seed)?;
    let threads = threads(args.threads);
    let title = args.config.file_stem().map_or("campaign".into(), |s| s.to_string_lossy().into_owned());
    let summary = if args.connect.is_empty() {
        run_local(&c, &args.out, &title, threads, &mut progress)
            .with_context(|| format!("running the campaign into {}", args.out.display()))?
    } else {
        crate::farm::farmed(&c, &args.connect, &args.prefix, args.task_samples, &args.out, &title)?
    };
    report(&summary, &args.out);
    Ok(())
}

/// The headline on stdout: success rate and p99 per controller.
pub fn report(summary: &sim::campaign::summary::Summary, out: &Path) {
    for (c, k) in summary.controllers.iter().enumerate() {
        let ok = summary.success(c);
        let e = sim::campaign::summary::stats(summary.errors(c).into_iter());
        println!(
            "{k}: {:.1} % of {} worlds within the bound, RMSE p50 {:.2} mm, p99 {:.2} mm",
            100.0 * ok.rate,
            ok.n,
            e.p50 * 1000.0,
            e.p99 * 1000.0
        );
    }
    println!(
        "wrote {}/{{samples.csv, samples.arrow, CAMPAIGN.md, cdf.svg, sensitivity.svg, vs_*.svg}}",
        out.display()
    );
}
