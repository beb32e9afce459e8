//! The offline delay and loss sweeps of `RELIABILITY.md` (issue 12), every point
//! from seeded repetitions, and each controller's delay margin:
//!
//! ```text
//! cargo run --release -p sim --example reliability_sweeps -- [--seeds 10] [--out docs/figures] [--threads N]
//! ```
//!
//! Writes `delay-offline.svg`, `loss-offline.svg`, `sweeps-offline.json` and
//! `sweeps-offline.md` (the tables) into `--out`.

use sim::fleet::LinkFaults;
use sim::sweep::{self, Line, Percentiles, Setup, DELAYS_MS, LOSSES, MARGIN_RMSE_M};
use sim::ControllerKind;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

const CONTROLLERS: [ControllerKind; 3] = [ControllerKind::Hinf, ControllerKind::Ibs, ControllerKind::HinfI];
/// The brief's jitter on the delay: plus or minus 20 %.
const JITTER: f64 = 0.2;
/// The loss sweep's target: at most 10 cm at 10 % loss.
const LOSS_BOUND_M: f64 = 0.10;

struct Options {
    seeds: u64,
    out: PathBuf,
    threads: usize,
}

fn options() -> Result<Options, String> {
    let mut o = Options {
        seeds: 10,
        out: PathBuf::from("docs/figures"),
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let value = args.next().ok_or_else(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--seeds" => o.seeds = value.parse().map_err(|e| format!("--seeds: {e}"))?,
            "--out" => o.out = value.into(),
            "--threads" => o.threads = value.parse().map_err(|e| format!("--threads: {e}"))?,
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    Ok(o)
}

/// One run of the sweep.
#[derive(Clone, Copy)]
struct Job {
    controller: ControllerKind,
    delay_ms: u64,
    faults: LinkFaults,
}

/// Runs every job on `threads` threads; the RMSE of each (infinite when diverged).
fn run_all(setup: &Setup, jobs: &[Job], threads: usize) -> Result<Vec<f64>, sweep::SweepError> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<f64, sweep::SweepError>>>> =
        Mutex::new((0..jobs.len()).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads.max(1) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(job) = jobs.get(i) else { break };
                let r = setup.run(job.controller, job.delay_ms, job.faults).map(|o| o.rmse_m());
                if let Ok(mut slots) = results.lock() {
                    slots[i] = Some(r);
                }
            });
        }
    });
    let slots = results.into_inner().unwrap_or_else(|p| p.into_inner());
    slots.into_iter().map(|r| r.unwrap_or(Ok(f64::NAN))).collect()
}

fn cm(x: f64) -> String {
    if x.is_finite() {
        format!("{:.2}", x * 100.0)
    } else {
        "diverged".into()
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let o = options()?;
    std::fs::create_dir_all(&o.out)?;
    let setup = Setup::default();
    let started = std::time::Instant::now();
    let mut md = String::new();
    let mut json = serde_json::Map::new();

    // Delay sweep, +-20 % jitter, seeded.
    let mut jobs = Vec::new();
    for c in CONTROLLERS {
        for d in DELAYS_MS {
            for seed in 0..o.seeds {
                jobs.push(Job { controller: c, delay_ms: d, faults: sweep::jitter(JITTER, seed) });
            }
        }
    }
    let rmse = run_all(&setup, &jobs, o.threads)?;
    let per = |c: ControllerKind, pick: &dyn Fn(&Job) -> bool| -> Vec<f64> {
        jobs.iter().zip(&rmse).filter(|(j, _)| j.controller == c && pick(j)).map(|(_, r)| *r).collect()
    };
    let mut lines = Vec::new();
    let _ = writeln!(md, "### Delay sweep, offline ({} seeds, +-20 % jitter, 100 Hz exchange)\n", o.seeds);
    let _ = writeln!(md, "| controller | delay [ms] | p50 [cm] | p99 [cm] |\n|---|---|---|---|");
    let mut delay_json = Vec::new();
    for c in CONTROLLERS {
        let mut points = Vec::new();
        for d in DELAYS_MS {
            let p = sweep::percentiles(&per(c, &|j| j.delay_ms == d));
            let _ = writeln!(md, "| {c} | {d} | {} | {} |", cm(p.p50_m), cm(p.p99_m));
            delay_json.push(serde_json::json!({"controller": c.to_string(), "delay_ms": d, "p50_m": p.p50_m, "p99_m": p.p99_m, "n": p.n}));
            points.push((d as f64, p));
        }
        lines.push(Line { name: c.to_string(), points });
    }
    json.insert("delay".into(), delay_json.into());
    std::fs::write(
        o.out.join("delay-offline.svg"),
        sweep::plot(
            "Formation error against leader-link delay (offline, +-20 % jitter)",
            "delay [ms]",
            &lines,
            MARGIN_RMSE_M,
        ),
    )?;

    // Delay margins, deterministic (no jitter), on both paths (path2 is four times as fast).
    let _ = writeln!(md, "\n### Delay margin, offline (first delay with RMSE > 20 cm; no jitter)\n");
    let _ = writeln!(
        md,
        "| scenario | controller | last within [ms] | margin [ms] | RMSE at 200 ms [cm] |\n|---|---|---|---|---|"
    );
    let mut margin_json = Vec::new();
    for scenario in ["path1", "path2"] {
        let s = Setup { scenario, ..setup };
        for c in CONTROLLERS {
            let m = sweep::delay_margin(&s, c, &DELAYS_MS, 60_000)?;
            let at200 = m.tried.iter().find(|(d, _)| *d == 200).map_or(f64::NAN, |(_, o)| o.rmse_m());
            let show = |x: Option<u64>| x.map_or("-".into(), |x| x.to_string());
            let _ = writeln!(
                md,
                "| {scenario} | {c} | {} | {} | {} |",
                show(m.last_within_ms),
                show(m.margin_ms),
                cm(at200)
            );
            margin_json.push(serde_json::json!({"scenario": scenario, "controller": c.to_string(),
                "last_within_ms": m.last_within_ms, "margin_ms": m.margin_ms,
                "tried": m.tried.iter().map(|(d, o)| serde_json::json!([d, o.rmse_m()])).collect::<Vec<_>>()}));
        }
    }
    json.insert("margin".into(), margin_json.into());

    // Loss sweep: random and bursty, no delay beyond the exchange.
    let mut jobs = Vec::new();
    for c in CONTROLLERS {
        for bursty in [false, true] {
            for rate in LOSSES {
                for seed in 0..o.seeds {
                    jobs.push(Job { controller: c, delay_ms: 0, faults: sweep::loss(rate, bursty, seed) });
                }
            }
        }
    }
    let rmse = run_all(&setup, &jobs, o.threads)?;
    let _ = writeln!(
        md,
        "\n### Loss sweep, offline ({} seeds; bursty: Gilbert, mean burst {} samples)\n",
        o.seeds,
        sweep::MEAN_BURST_SAMPLES
    );
    let _ = writeln!(md, "| controller | loss | kind | p50 [cm] | p99 [cm] |\n|---|---|---|---|---|");
    let mut lines = Vec::new();
    let mut loss_json = Vec::new();
    for c in CONTROLLERS {
        for bursty in [false, true] {
            let kind = if bursty { "bursty" } else { "random" };
            let mut points: Vec<(f64, Percentiles)> = Vec::new();
            for rate in LOSSES {
                let values: Vec<f64> = jobs
                    .iter()
                    .zip(&rmse)
                    .filter(|(j, _)| {
                        j.controller == c
                            && (j.faults.loss.mean_rate() - rate).abs() < 1e-9
                            && matches!(j.faults.loss, sim::fleet::Loss::Bursty { .. }) == bursty
                    })
                    .map(|(_, r)| *r)
                    .collect();
                let p = sweep::percentiles(&values);
                let _ = writeln!(
                    md,
                    "| {c} | {:.0} % | {kind} | {} | {} |",
                    rate * 100.0,
                    cm(p.p50_m),
                    cm(p.p99_m)
                );
                loss_json.push(serde_json::json!({"controller": c.to_string(), "loss": rate, "kind": kind,
                    "p50_m": p.p50_m, "p99_m": p.p99_m, "n": p.n}));
                points.push((rate * 100.0, p));
            }
            lines.push(Line { name: format!("{c} {kind}"), points });
        }
    }
    json.insert("loss".into(), loss_json.into());
    std::fs::write(
        o.out.join("loss-offline.svg"),
        sweep::plot("Formation error against leader-link loss (offline)", "loss [%]", &lines, LOSS_BOUND_M),
    )?;
    std::fs::write(o.out.join("sweeps-offline.json"), serde_json::to_string_pretty(&json)?)?;
    std::fs::write(o.out.join("sweeps-offline.md"), &md)?;
    print!("{md}");
    eprintln!("done in {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}
