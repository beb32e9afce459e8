//! Closed-loop behaviour of both controllers on the paper's scenarios.

use sim::config::OutputOptions;
use sim::metrics::RunMetrics;
use sim::output::run_to_dir;
use sim::runner::evaluate;
use sim::{Circumstance, ControllerKind, RunSpec, Scenario};

fn spec(scenario: &str, circumstance: Circumstance, controller: ControllerKind) -> RunSpec {
    RunSpec::new(Scenario::named(scenario).expect("known"), circumstance, controller, 1).expect("valid gains")
}

fn fly(scenario: &str, circumstance: Circumstance, controller: ControllerKind) -> RunMetrics {
    evaluate(&spec(scenario, circumstance, controller), &mut [])
}

#[test]
fn path1_nominal_both_controllers_hold_formation_under_5_cm() {
    for c in [ControllerKind::Hinf, ControllerKind::Ibs] {
        let m = fly("path1", Circumstance::Nominal, c);
        assert!(m.finite);
        let peak = |i: usize| m.vehicles[i].peak_after_m.expect("flown after the transient");
        assert!(peak(1) < 0.05, "{c}: peak formation error after transient {}", peak(1));
        assert!(peak(0) < 0.05, "{c}: peak leader error after transient {}", peak(0));
    }
}

/// Stated recovery times (to within 1 cm of the pulse-free twin, held 1 s): H-infinity within
/// 5 s of each pulse onset, IBS within 9 s. Measured: about 3.4 s and 7.7 s.
#[test]
fn path1_disturbed_both_recover_after_every_pulse() {
    for (c, limit_s) in [(ControllerKind::Hinf, 5.0), (ControllerKind::Ibs, 9.0)] {
        let m = fly("path1", Circumstance::Disturbed, c);
        for v in &m.vehicles {
            assert_eq!(v.pulses.len(), 3);
            for p in &v.pulses {
                let r = p.recovery_s.unwrap_or(f64::INFINITY);
                assert!(r < limit_s, "{c} {} pulse at {} s: recovery {r} s", v.role, p.start_s);
                assert!(p.response_peak_m > 0.05, "the pulse must visibly push the vehicle");
            }
        }
    }
}

#[test]
fn model_error_shows_the_missing_integral_of_h_infinity() {
    // +30 % mass under a PD law settles 0.3 g / K_p = 0.736 m low; IBS integrates it away.
    let h = fly("path1", Circumstance::Plus30, ControllerKind::Hinf);
    let b = fly("path1", Circumstance::Plus30, ControllerKind::Ibs);
    let (h, b) = (h.leader_rmse_after_m.expect("sampled"), b.leader_rmse_after_m.expect("sampled"));
    assert!((h - 0.3 * 9.81 / 4.0).abs() < 1e-3, "{h}");
    assert!(b < 0.01, "{b}");
}

#[test]
fn more_followers_fly_collision_free_and_in_formation() {
    let mut s = spec("path2", Circumstance::Nominal, ControllerKind::Hinf);
    s.controllers = vec![ControllerKind::Hinf; 5];
    s.duration_s = 40.0;
    let m = evaluate(&s, &mut []);
    assert_eq!(m.vehicles.len(), 5);
    for v in &m.vehicles[1..] {
        let peak = v.peak_after_m.expect("flown after the transient");
        assert!(peak < 0.05, "{peak}");
    }
}

#[test]
fn two_runs_give_bit_identical_logs() {
    let dir = std::env::temp_dir().join(format!("swarm-determinism-{}", std::process::id()));
    let mut s = spec("path2", Circumstance::Disturbed, ControllerKind::Ibs);
    s.duration_s = 25.0;
    s.delay_steps = 3;
    let opts = OutputOptions { log_hz: 1000.0 };
    run_to_dir(&s, &opts, &dir.join("a"), "a").expect("first run");
    run_to_dir(&s, &opts, &dir.join("b"), "b").expect("second run");
    let a = std::fs::read(dir.join("a/log.csv")).expect("log a");
    let b = std::fs::read(dir.join("b/log.csv")).expect("log b");
    assert_eq!(a.iter().filter(|&&c| c == b'\n').count(), 25_001, "one header and a row per step");
    assert!(a == b, "logs differ");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_shorter_than_the_transient_has_null_after_transient_metrics() {
    let mut s = spec("path1", Circumstance::Nominal, ControllerKind::Hinf);
    s.duration_s = 2.0;
    let m = evaluate(&s, &mut []);
    assert!(m.leader_rmse_m.is_some_and(f64::is_finite));
    assert_eq!(
        (m.leader_rmse_after_m, m.formation_rmse_after_m, m.distance_rmse_after_m),
        (None, None, None)
    );
    let json = serde_json::to_value(&m).expect("json");
    assert!(
        json["vehicles"][1]["rmse_after_m"].is_null() && json["vehicles"][1]["peak_after_m"].is_null(),
        "{json}"
    );
}

#[test]
fn golden_metrics_do_not_drift() {
    let m = fly("path1", Circumstance::Disturbed, ControllerKind::Hinf);
    let got = serde_json::to_value(&m).expect("serialisable");
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/path1-disturbed-hinf.json");
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::write(&path, serde_json::to_string_pretty(&got).expect("json") + "\n")
            .expect("write golden");
    }
    let want: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&path).expect("golden file (UPDATE_GOLDEN=1 writes it)"),
    )
    .expect("json");
    let mut diffs = Vec::new();
    compare("", &got, &want, &mut diffs);
    assert!(diffs.is_empty(), "metrics drifted from {}:\n{}", path.display(), diffs.join("\n"));
}

/// Numbers agree to a relative 1e-9 (or 1e-12 absolute); everything else exactly, keys
/// included: a metric added or removed is a drift too.
fn compare(at: &str, got: &serde_json::Value, want: &serde_json::Value, diffs: &mut Vec<String>) {
    use serde_json::Value::*;
    match (got, want) {
        (Number(a), Number(b)) => {
            let (a, b) = (a.as_f64().unwrap_or(f64::NAN), b.as_f64().unwrap_or(f64::NAN));
            if (a - b).abs() > 1e-12 + 1e-9 * b.abs() {
                diffs.push(format!("{at}: {a} != {b}"));
            }
        }
        (Object(a), Object(b)) => {
            for (k, v) in b {
                match a.get(k) {
                    Some(g) => compare(&format!("{at}.{k}"), g, v, diffs),
                    None => diffs.push(format!("{at}.{k}: missing")),
                }
            }
            for k in a.keys().filter(|k| !b.contains_key(*k)) {
                diffs.push(format!("{at}.{k}: not in the golden file"));
            }
        }
        (Array(a), Array(b)) if a.len() == b.len() => {
            for (i, (g, w)) in a.iter().zip(b).enumerate() {
                compare(&format!("{at}[{i}]"), g, w, diffs);
            }
        }
        (a, b) if a == b => {}
        (a, b) => diffs.push(format!("{at}: {a} != {b}")),
    }
}

/// A steady side wind pushes H-infinity's formation off by about `F / (m K_p)` and hinf-i's
/// observer takes it out; gusts are felt (an L2 gain is measured) and are bounded.
#[test]
fn wind_and_gusts_reach_the_flight_and_hinf_i_rejects_a_steady_wind() {
    let windy = |c: ControllerKind| {
        let mut s = spec("path1", Circumstance::Nominal, c);
        s.duration_s = 30.0;
        s.wind = Some(plant::Wind::Constant { force_n: [0.0, 0.5, 0.0] });
        evaluate(&s, &mut [])
    };
    let (h, i) = (windy(ControllerKind::Hinf), windy(ControllerKind::HinfI));
    let (eh, ei) = (h.formation_rmse_after_m.expect("after"), i.formation_rmse_after_m.expect("after"));
    // 0.5 N on 0.5 kg against K_p = 4: a 0.25 m offset.
    assert!((eh - 0.25).abs() < 0.03, "H-infinity in a steady 0.5 N wind: {eh}");
    assert!(ei < 0.01, "hinf-i in a steady 0.5 N wind: {ei}");
    assert!(h.vehicles.iter().all(|v| v.l2_gain.is_some()), "wind runs the undisturbed twin");

    let mut s = spec("path1", Circumstance::Nominal, ControllerKind::Hinf);
    s.duration_s = 30.0;
    s.gusts = Some(plant::Gusts { amplitude_n: [0.3, 0.3, 0.1], period_s: 0.5, seed: 11 });
    let gusty = evaluate(&s, &mut []);
    let calm = evaluate(&spec("path1", Circumstance::Nominal, ControllerKind::Hinf), &mut []);
    let e = gusty.formation_rmse_after_m.expect("after");
    assert!(gusty.finite && e > 1e-3 && e < 0.1, "gusts of 0.3 N: {e}");
    assert!(e > 10.0 * calm.formation_rmse_after_m.expect("after"));
    assert_eq!(evaluate(&s, &mut []).formation_rmse_after_m, Some(e), "gusts are deterministic");
}
