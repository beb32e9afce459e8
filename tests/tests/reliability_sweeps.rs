//! The realtime delay and loss sweeps of issue 12 (figures 4 and 5) across network namespaces:
//! a long run, not CI (ignored; about 40 s per mission):
//!
//! ```text
//! SWEEP_REPS=3 cargo test -p integration-tests --test reliability_sweeps -- --ignored --nocapture
//! ```
//!
//! Each point is `SWEEP_REPS` missions (default 3) of `SWEEP_DURATION_S` (default 25 s) with
//! the leader's link delayed (`link-delay`) or lossy (random or Gilbert-Elliott packet loss,
//! with netem or `link-netem`), next to the offline runner's value for the same run length;
//! writes `docs/figures/sweeps-realtime.json`, `delay-realtime.svg` and `loss-realtime.svg`.
//! `SWEEP_CONTROLLERS` (comma separated, default `hinf,ibs`) flies others, `SWEEP_KINDS`
//! (default `delay,loss,bursty`) picks the sweeps, `SWEEP_TCP=tuned` flies with the lossy-link
//! TCP profile (`Lab::tune_tcp_for_loss`); for anything but the defaults the files are named
//! after it (`sweeps-realtime-hinf-i.json`, `...-loss-bursty-tuned-tcp.json`), so the default
//! figures stay.

use std::fmt::Write as _;

use integration_tests::deploy::fleet::{self, docs_figures, FleetLab};
use sim::sweep::{self, jitter, loss, Line, Setup, DELAYS_MS, LOSSES, MEAN_BURST_SAMPLES};
use sim::ControllerKind;

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// The controllers of the default run (RELIABILITY.md's figures).
const CONTROLLERS: &str = "hinf,ibs";

#[test]
#[ignore = "a long run: the realtime sweeps of RELIABILITY.md"]
fn realtime_delay_and_loss_sweeps() {
    if let Some(why) = fleet::unavailable() {
        integration_tests::skip(&format!("the realtime sweeps: {why}"));
        return;
    }
    let reps: u64 = env_or("SWEEP_REPS", 3);
    let duration_s: f64 = env_or("SWEEP_DURATION_S", 25.0);
    let names: String = env_or("SWEEP_CONTROLLERS", CONTROLLERS.to_owned());
    let controllers: Vec<ControllerKind> = names
        .split(',')
        .map(|c| {
            serde_json::from_value(serde_json::json!(c)).unwrap_or_else(|e| panic!("controller {c:?}: {e}"))
        })
        .collect();
    let mut suffix =
        if names == CONTROLLERS { String::new() } else { format!("-{}", names.replace(',', "-")) };
    let kinds: String = env_or("SWEEP_KINDS", "delay,loss,bursty".to_owned());
    let tuned = std::env::var("SWEEP_TCP").is_ok_and(|v| v == "tuned");
    if tuned || kinds != "delay,loss,bursty" {
        let tcp = if tuned { "-tuned-tcp" } else { "" };
        suffix = format!("{suffix}-{}{tcp}", kinds.replace(',', "-"));
    }
    let fleet = FleetLab::new("rel-sweep", 1);
    if tuned {
        fleet.lab.tune_tcp_for_loss();
    }
    // Loss needs netem or link-netem; the delay goes through `link-delay` either way.
    let netem_ok = fleet::netem_unavailable().is_none();
    let has = |k: &str| kinds.split(',').any(|x| x == k);
    let setup = Setup { duration_s: Some(duration_s), ..Setup::default() };
    let mut json = Vec::new();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| controller | leader's link | realtime p50 [cm] | realtime p99 [cm] | offline p50 [cm] \
        | runs |\n|---|---|---|---|---|---|"
    );
    let mut delay_lines = Vec::new();
    let mut loss_lines = Vec::new();
    for c in controllers {
        let mut realtime_delay = Vec::new();
        let mut offline_delay = Vec::new();
        let mut realtime_loss = Vec::new();
        let mut realtime_bursty = Vec::new();
        // The brief's levels, then around the runtime's leader timeout (500 ms), where a
        // realtime follower starts to hold.
        // Bursty: Gilbert-Elliott per packet, bursts of MEAN_BURST_SAMPLES packets on average.
        let bursty = |l: f64| {
            let r = 1.0 / MEAN_BURST_SAMPLES;
            format!("loss gemodel {}% {}% 100% 0%", 100.0 * l * r / (1.0 - l), 100.0 * r)
        };
        let points: Vec<(String, f64, bool, sim::fleet::LinkFaults, u64)> = DELAYS_MS
            .iter()
            .chain(&[300, 450, 550, 700])
            .filter(|_| has("delay"))
            .map(|&d| (format!("delay {d} ms +-20 %"), d as f64, true, jitter(0.2, 0), d))
            .chain(
                LOSSES
                    .iter()
                    .filter(|_| netem_ok && has("loss"))
                    .map(|&l| (format!("loss {}%", l * 100.0), l * 100.0, false, loss(l, false, 0), 0)),
            )
            .chain(
                LOSSES
                    .iter()
                    .filter(|_| netem_ok && has("bursty"))
                    .map(|&l| (bursty(l), l * 100.0, false, loss(l, true, 0), 0)),
            )
            .collect();
        for (netem, x, is_delay, faults, delay_ms) in points {
            let (mut runs, mut changes) = (Vec::new(), Vec::new());
            for _ in 0..reps {
                if !is_delay {
                    fleet.netem("lead", &netem);
                }
                let (rmse, flight) = fleet.fly(&c.to_string(), duration_s, if is_delay { x } else { 0.0 });
                fleet.netem("lead", "");
                runs.push(rmse.unwrap_or(f64::INFINITY));
                changes.push(fleet::leader_changes(&flight.seen));
                eprintln!(
                    "{c} [{netem}]: {:?}, {} leader change(s)",
                    runs.last(),
                    changes.last().unwrap_or(&0)
                );
            }
            let offline: Vec<f64> = (0..reps.max(1))
                .map(|seed| {
                    let f = sim::fleet::LinkFaults { seed, ..faults };
                    setup.run(c, delay_ms, f).expect("offline").rmse_m()
                })
                .collect();
            let (rt, off) = (sweep::percentiles(&runs), sweep::percentiles(&offline));
            let _ = writeln!(
                md,
                "| {c} | {} | {:.2} | {:.2} | {:.2} | {} |",
                netem,
                rt.p50_m * 100.0,
                rt.p99_m * 100.0,
                off.p50_m * 100.0,
                rt.n
            );
            json.push(serde_json::json!({"controller": c.to_string(), "netem": netem, "x": x,
                "realtime_m": runs, "leader_changes": changes, "offline_m": offline}));
            if is_delay {
                realtime_delay.push((x, rt));
                offline_delay.push((x, off));
            } else if netem.contains("gemodel") {
                realtime_bursty.push((x, rt));
            } else {
                realtime_loss.push((x, rt));
            }
        }
        delay_lines.push(Line { name: format!("{c} realtime"), points: realtime_delay });
        delay_lines.push(Line { name: format!("{c} offline"), points: offline_delay });
        loss_lines.push(Line { name: format!("{c} realtime, random"), points: realtime_loss });
        loss_lines.push(Line { name: format!("{c} realtime, bursty"), points: realtime_bursty });
    }
    let out = docs_figures();
    std::fs::create_dir_all(&out).expect("docs/figures");
    std::fs::write(
        out.join(format!("sweeps-realtime{suffix}.json")),
        serde_json::to_string_pretty(&json).expect("json"),
    )
    .expect("write");
    std::fs::write(out.join(format!("sweeps-realtime{suffix}.md")), &md).expect("write");
    let title = format!(
        "Formation error against leader-link delay, realtime over netns ({reps} runs of {duration_s} s)"
    );
    if has("delay") {
        std::fs::write(
            out.join(format!("delay-realtime{suffix}.svg")),
            sweep::plot(&title, "delay [ms]", &delay_lines, sweep::MARGIN_RMSE_M),
        )
        .expect("write");
    }
    if netem_ok && (has("loss") || has("bursty")) {
        loss_lines.retain(|l| !l.points.is_empty());
        let tcp = if tuned { ", lossy-link TCP" } else { "" };
        let title = format!(
            "Formation error against leader-link packet loss, realtime over netns{tcp} ({reps} runs of {duration_s} s)"
        );
        std::fs::write(
            out.join(format!("loss-realtime{suffix}.svg")),
            sweep::plot(&title, "loss [%]", &loss_lines, 0.10),
        )
        .expect("write");
    }
    print!("{md}");
}
