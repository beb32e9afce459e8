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
    // `SWEEP_POINTS=300,450`: only these levels (ms or %), so that a sweep can be split over
    // parallel runs (`SWEEP_TAG` names each part's files; `realtime_sweep_figures` merges).
    let only: Option<Vec<f64>> = std::env::var("SWEEP_POINTS")
        .ok()
        .map(|v| v.split(',').filter_map(|x| x.trim().parse().ok()).collect());
    let wanted = |x: f64| only.as_ref().is_none_or(|o| o.iter().any(|p| (p - x).abs() < 1e-9));
    if let Ok(tag) = std::env::var("SWEEP_TAG") {
        suffix = format!("-part-{tag}");
    }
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
        for (netem, x, is_delay, faults, delay_ms) in points.into_iter().filter(|p| wanted(p.1)) {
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
                "realtime_m": runs, "leader_changes": changes, "offline_m": offline,
                "tcp": if tuned { "tuned" } else { "default" }, "duration_s": duration_s}));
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

/// Merges the parts of a split sweep (`docs/figures/sweeps-realtime-part-*.json`, one per
/// `SWEEP_TAG`) into `sweeps-realtime.{json,md}`, `delay-realtime.svg` and `loss-realtime.svg`.
#[test]
#[ignore = "renders the figures of a split realtime sweep"]
fn realtime_sweep_figures() {
    let out = docs_figures();
    let mut entries: Vec<serde_json::Value> = Vec::new();
    let mut parts: Vec<_> = std::fs::read_dir(&out)
        .expect("docs/figures")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("sweeps-realtime-part-")))
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    parts.sort();
    for part in &parts {
        let text = std::fs::read_to_string(part).expect("part");
        let v: Vec<serde_json::Value> = serde_json::from_str(&text).expect("part json");
        entries.extend(v);
    }
    assert!(!entries.is_empty(), "no sweeps-realtime-part-*.json in {}", out.display());
    // Parts that flew the same point (more repetitions run later) pool their runs.
    let mut pooled: Vec<serde_json::Value> = Vec::new();
    for e in entries {
        let same =
            |p: &&mut serde_json::Value| p["controller"] == e["controller"] && p["netem"] == e["netem"];
        match pooled.iter_mut().find(same) {
            Some(p) => {
                // The offline runs are the same seeds in every part: kept once.
                for k in ["realtime_m", "leader_changes"] {
                    if let (Some(into), Some(from)) = (p[k].as_array().cloned(), e[k].as_array()) {
                        p[k] =
                            serde_json::Value::Array(into.into_iter().chain(from.iter().cloned()).collect());
                    }
                }
            }
            None => pooled.push(e),
        }
    }
    let mut entries = pooled;
    let nums = |e: &serde_json::Value, k: &str| -> Vec<f64> {
        e[k].as_array()
            .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::INFINITY)).collect())
            .unwrap_or_default()
    };
    let mut md = String::from(
        "| controller | leader's link | realtime p50 [cm] | realtime p99 [cm] | offline p50 [cm] | runs | runs with a leader change |\n\
         |---|---|---|---|---|---|---|\n",
    );
    let (mut delay_lines, mut loss_lines): (Vec<Line>, Vec<Line>) = (Vec::new(), Vec::new());
    let line = |lines: &mut Vec<Line>, name: String, x: f64, p: sweep::Percentiles| match lines
        .iter_mut()
        .find(|l| l.name == name)
    {
        Some(l) => l.points.push((x, p)),
        None => lines.push(Line { name, points: vec![(x, p)] }),
    };
    entries.sort_by(|a, b| {
        let key = |e: &serde_json::Value| {
            (
                e["controller"].as_str().unwrap_or("").to_owned(),
                e["netem"].as_str().unwrap_or("").contains("gemodel"),
                e["netem"].as_str().unwrap_or("").starts_with("delay"),
            )
        };
        key(a).cmp(&key(b)).then(a["x"].as_f64().unwrap_or(0.0).total_cmp(&b["x"].as_f64().unwrap_or(0.0)))
    });
    let (mut reps, mut duration_s) = (0, 0.0);
    for e in &entries {
        let (c, netem, x) = (
            e["controller"].as_str().unwrap_or("?"),
            e["netem"].as_str().unwrap_or("?"),
            e["x"].as_f64().unwrap_or(0.0),
        );
        let (rt, off) =
            (sweep::percentiles(&nums(e, "realtime_m")), sweep::percentiles(&nums(e, "offline_m")));
        let changed = e["leader_changes"]
            .as_array()
            .map_or(0, |a| a.iter().filter(|n| n.as_u64().unwrap_or(0) > 0).count());
        reps = reps.max(rt.n);
        duration_s = e["duration_s"].as_f64().unwrap_or(duration_s);
        let label =
            if netem.contains("gemodel") { format!("bursty {x} % (`{netem}`)") } else { netem.to_owned() };
        let _ = writeln!(
            md,
            "| {c} | {label} | {:.2} | {:.2} | {:.2} | {} | {changed} |",
            rt.p50_m * 100.0,
            rt.p99_m * 100.0,
            off.p50_m * 100.0,
            rt.n
        );
        if netem.starts_with("delay") {
            line(&mut delay_lines, format!("{c} realtime"), x, rt);
            line(&mut delay_lines, format!("{c} offline"), x, off);
        } else if netem.contains("gemodel") {
            line(&mut loss_lines, format!("{c} realtime, bursty"), x, rt);
        } else {
            line(&mut loss_lines, format!("{c} realtime, random"), x, rt);
        }
    }
    std::fs::write(out.join("sweeps-realtime.json"), serde_json::to_string_pretty(&entries).expect("json"))
        .expect("write");
    std::fs::write(out.join("sweeps-realtime.md"), &md).expect("write");
    let runs = format!("{reps} runs of {duration_s} s per point");
    if !delay_lines.is_empty() {
        let title = format!("Formation error against leader-link delay, realtime over netns ({runs})");
        std::fs::write(
            out.join("delay-realtime.svg"),
            sweep::plot(&title, "delay [ms]", &delay_lines, sweep::MARGIN_RMSE_M),
        )
        .expect("write");
    }
    if !loss_lines.is_empty() {
        let title = format!("Formation error against leader-link packet loss, realtime over netns ({runs})");
        std::fs::write(out.join("loss-realtime.svg"), sweep::plot(&title, "loss [%]", &loss_lines, 0.10))
            .expect("write");
    }
    print!("{md}");
}
