//! The long fault runs behind RELIABILITY.md (issue 12), as root, in network namespaces; not
//! in CI (`tests/tests/faults.rs` runs each figure once there).
//!
//! ```text
//! cargo build --workspace --bins --tests
//! sudo target/debug/chaos figure1 --reps 10 --seed 1     # leader SIGSTOP 5 s
//! sudo target/debug/chaos figure2 --reps 10 --seed 1     # leader link down 10 s, healed
//! sudo target/debug/chaos figure3 --reps 10 --seed 1     # coordinator SIGKILL 5 s, restart
//! sudo target/debug/chaos soak --minutes 30 --seed 1     # seeded random faults
//! ```
//!
//! A repetition's fault starts at a seeded mission time in [12, 14) s. Each prints one line
//! per repetition (values and violations), then p50 and p99 of every value; the soak prints
//! each mission's fault and whether the invariants held. Exit status 1 when an invariant broke.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use integration_tests::deploy::invariants::percentile;
use integration_tests::deploy::scenarios::{self, FleetLab, Outcome, Rng, FAULT_AT_S};

fn flag(args: &[String], name: &str, default: u64) -> Result<u64> {
    match args.iter().position(|a| a == name) {
        None => Ok(default),
        Some(i) => args.get(i + 1).context("a value")?.parse().with_context(|| name.to_string()),
    }
}

fn summary(name: &str, outcomes: &[Outcome]) -> usize {
    let mut values: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for o in outcomes {
        for (k, v) in &o.values {
            values.entry(k).or_default().push(*v);
        }
    }
    println!("== {name}: {} repetitions", outcomes.len());
    for (k, v) in &values {
        let p = |q| percentile(v, q).map_or("-".into(), |x| format!("{x:.3}"));
        println!("{k:>20}: p50 {:>10}  p99 {:>10}  (n {})", p(50.0), p(99.0), v.len());
    }
    let broken: usize = outcomes.iter().map(|o| o.violations.len()).sum();
    println!("{:>20}: {broken}", "violations");
    broken
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(what) = args.first().cloned() else {
        bail!("usage: chaos figure1|figure2|figure3 [--reps N] [--seed S] | soak [--minutes M] [--seed S]");
    };
    if let Some(why) = integration_tests::deploy::netns::unavailable() {
        bail!("cannot build the lab: {why}");
    }
    let seed = flag(&args, "--seed", 1)?;
    let mut rng = Rng::new(seed);
    let mut fleet = FleetLab::start(&format!("chaos-{what}"), 4);
    let mut outcomes = Vec::new();
    let broken = if what == "soak" {
        let until = Instant::now() + Duration::from_secs(60 * flag(&args, "--minutes", 30)?);
        let mut n = 0;
        while Instant::now() < until {
            let (at_s, fault) = scenarios::soak_fault(seed, n);
            let outcome = scenarios::soak_mission(&mut fleet, at_s, fault);
            println!(
                "soak {n} seed {seed}: {fault:?} at {at_s:.2} s: {:?} {:?}",
                outcome.values, outcome.violations
            );
            outcomes.push(outcome);
            n += 1;
        }
        summary("soak", &outcomes)
    } else {
        for rep in 0..flag(&args, "--reps", 10)? {
            let at_s = rng.uniform(FAULT_AT_S, FAULT_AT_S + 2.0);
            fleet.wait_roster(Duration::from_secs(60));
            fleet.forget();
            let outcome = match what.as_str() {
                "figure1" => scenarios::leader_stopped(&mut fleet, 5.0, at_s),
                "figure2" => scenarios::leader_partitioned(&mut fleet, 10.0, at_s),
                "figure3" => scenarios::coordinator_killed(&mut fleet, 5.0, at_s),
                other => bail!("unknown run {other}"),
            };
            println!(
                "{what} rep {rep} seed {seed} at {at_s:.2} s: {:?} {:?}",
                outcome.values, outcome.violations
            );
            outcomes.push(outcome);
        }
        summary(&what, &outcomes)
    };
    // The lab goes before the exit: `exit` runs no destructors, the namespaces would stay.
    drop(fleet);
    if broken > 0 {
        std::process::exit(1);
    }
    Ok(())
}
