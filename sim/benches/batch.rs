//! The batched core against the scalar runner and the batched peers, side by side in one run
//! (BENCHMARKS.md, issue 15):
//! - agent-steps/s of `sim::batch::run` with streaming metrics on every core, two-vehicle
//!   path1 flights (nominal: no twins; disturbed with gusts: both twins fly, counted apart);
//! - the scalar runner (`sim::runner::evaluate`, one world per thread) on the same worlds;
//! - crazyflow (JAX on the CPU) at 10k and 100k worlds and RotorPy, through
//!   `sim/benches/peers.py` in `target/bench-venv` when it exists (BENCHMARKS.md says how to
//!   make it), and the ratios.
//!
//! `BATCH_WORLDS` (default 512) and `BATCH_SECONDS` (flight length, default 20) size the
//! batch; `BATCH_ONLY=nominal` (or `disturbed`) flies one case, `SCALAR=0` skips the scalar
//! runner, `PEERS=0` the peers, `PEER_WORLDS=10000,100000` sets crazyflow's world counts;
//! `BATCH_ISA=baseline` (or `avx2`, `avx512`) picks the block step's instruction set instead of
//! the widest this CPU has.

use sim::batch::Isa;
use sim::metrics::RunMetrics;
use sim::{Circumstance, ControllerKind, RunSpec, Scenario};
use std::path::Path;
use std::process::Command;
use std::time::Instant;

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn worlds(n: usize, seconds: f64, circumstance: Circumstance, gusts: bool) -> Vec<RunSpec> {
    (0..n)
        .map(|i| {
            let kind = if i % 2 == 0 { ControllerKind::Hinf } else { ControllerKind::HinfI };
            let mut s = RunSpec::new(Scenario::named("path1").expect("known"), circumstance, kind, 1)
                .expect("default gains");
            s.duration_s = seconds;
            if gusts {
                s.gusts = Some(plant::Gusts { amplitude_n: [0.3, 0.3, 0.1], period_s: 0.5, seed: i as u64 });
            }
            s
        })
        .collect()
}

/// Agent-steps of the flown fleet, and of every fleet (the twins included).
fn agent_steps(specs: &[RunSpec]) -> (f64, f64) {
    specs.iter().fold((0.0, 0.0), |(main, all), s| {
        let n = (s.steps() * (s.followers() as u64 + 1)) as f64;
        let fleets = 1.0
            + f64::from(u8::from(s.has_disturbance_signal()))
            + f64::from(u8::from(!s.pulses().is_empty()));
        (main + n, all + n * fleets)
    })
}

fn scalar(specs: &[RunSpec], threads: usize) -> Vec<RunMetrics> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let out = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(s) = specs.get(i) else { break };
                let m = sim::runner::evaluate(s, &mut []);
                if let Ok(mut o) = out.lock() {
                    o.push((i, m));
                }
            });
        }
    });
    let mut v = out.into_inner().unwrap_or_default();
    v.sort_by_key(|x| x.0);
    v.into_iter().map(|x| x.1).collect()
}

struct Row {
    what: String,
    rate: f64,
    /// Agent-steps per CPU second, when measured: what one core does (less sensitive to load).
    per_cpu: Option<f64>,
}

/// CPU seconds this process has used (user + system, every thread; /proc/self/stat).
fn cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the command name's closing parenthesis; utime and stime are 14 and 15.
    let rest = stat.rsplit_once(')').map_or("", |x| x.1);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    (tick(11) + tick(12)) / 100.0
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map_or_else(|_| "?".into(), |s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
}

fn main() {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let n = env_or("BATCH_WORLDS", 512usize);
    let seconds = env_or("BATCH_SECONDS", 20.0f64);
    let isa = match std::env::var("BATCH_ISA").as_deref() {
        Ok("baseline") => Isa::Baseline,
        Ok("avx2") => Isa::Avx2,
        Ok("avx512") => Isa::Avx512,
        _ => Isa::best(),
    };
    // A variant this CPU lacks runs the baseline's step: say which ran.
    let isa = if isa.supported() { isa } else { Isa::Baseline };
    println!("block step: {isa:?}");
    println!("load average before: {}", load());
    let mut rows: Vec<Row> = Vec::new();
    for (name, circumstance, gusts) in
        [("nominal", Circumstance::Nominal, false), ("disturbed + gusts", Circumstance::Disturbed, true)]
    {
        if std::env::var("BATCH_ONLY").is_ok_and(|only| !name.starts_with(only.as_str())) {
            continue;
        }
        let specs = worlds(n, seconds, circumstance, gusts);
        let (main, all) = agent_steps(&specs);
        let (t, c) = (Instant::now(), cpu_s());
        let batched = sim::batch::run_with(&specs, threads, isa);
        let (wall, cpu) = (t.elapsed().as_secs_f64(), cpu_s() - c);
        if env_or("SCALAR", 1u8) == 0 {
            println!("{name}: batch {wall:.2} s");
            rows.push(Row {
                what: format!("sim::batch, {name}, {n} worlds, with metrics"),
                rate: main / wall,
                per_cpu: Some(main / cpu),
            });
            continue;
        }
        let (t, c) = (Instant::now(), cpu_s());
        let reference = scalar(&specs, threads);
        let (scalar_wall, scalar_cpu) = (t.elapsed().as_secs_f64(), cpu_s() - c);
        let same = batched
            .iter()
            .zip(&reference)
            .all(|(a, b)| serde_json::to_string(a).ok() == serde_json::to_string(b).ok());
        println!(
            "{name}: {n} worlds x 2 vehicles x {seconds} s at 1 kHz, {threads} threads: batch \
                {wall:.2} s, scalar {scalar_wall:.2} s, metrics identical: {same}"
        );
        rows.push(Row {
            what: format!("sim::batch, {name}, {n} worlds, with metrics"),
            rate: main / wall,
            per_cpu: Some(main / cpu),
        });
        if all > main {
            rows.push(Row {
                what: format!("sim::batch, {name}, every fleet stepped (twins too)"),
                rate: all / wall,
                per_cpu: Some(all / cpu),
            });
        }
        rows.push(Row {
            what: format!("scalar runner, {name}, {n} worlds, with metrics"),
            rate: main / scalar_wall,
            per_cpu: Some(main / scalar_cpu),
        });
    }
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/bench-venv/bin/python");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/peers.py");
    let mut best_crazyflow = 0.0f64;
    if env_or("PEERS", 1u8) == 1 && python.exists() {
        let counts = std::env::var("PEER_WORLDS").unwrap_or_else(|_| "10000,100000".into());
        println!("load average before the peers: {}", load());
        // MuJoCo leaves its log in the working directory: keep it in target/.
        let cwd = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target");
        match Command::new(&python).arg(&script).args(counts.split(',')).current_dir(cwd).output() {
            Ok(out) => {
                for line in String::from_utf8_lossy(&out.stdout).lines() {
                    let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else { continue };
                    let rate = v["agent_steps_per_s"].as_f64().unwrap_or(0.0);
                    let peer = v["peer"].as_str().unwrap_or("?");
                    if peer == "crazyflow" {
                        best_crazyflow = best_crazyflow.max(rate);
                    }
                    rows.push(Row {
                        what: format!(
                            "{peer}, {}, {} worlds",
                            v["config"].as_str().unwrap_or(""),
                            v["worlds"]
                        ),
                        rate,
                        per_cpu: None,
                    });
                }
                if !out.status.success() {
                    println!("peers.py failed: {}", String::from_utf8_lossy(&out.stderr));
                }
            }
            Err(e) => println!("peers.py did not start: {e}"),
        }
    } else {
        println!("peers skipped (PEERS=0 or no {})", python.display());
    }
    println!("load average after: {}", load());
    println!("\n| measurement | agent-steps/s | per CPU second | x best crazyflow |\n|---|---|---|---|");
    for r in &rows {
        let ratio = if best_crazyflow > 0.0 { format!("{:.1}", r.rate / best_crazyflow) } else { "-".into() };
        let per_cpu = r.per_cpu.map_or("-".into(), |x| format!("{x:.3e}"));
        println!("| {} | {:.3e} | {per_cpu} | {ratio} |", r.what, r.rate);
    }
}
