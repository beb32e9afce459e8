//! hinf-i against issue 16's targets on the paper's paths, and windup under a long saturation.

use control::Target;
use nalgebra::Vector3;
use plant::{Axis, DisturbanceModel, ForcePulse};
use sim::metrics::RunMetrics;
use sim::runner::evaluate;
use sim::{Circumstance, ControllerKind, RunSpec, Scenario};

fn fly(scenario: &str, circumstance: Circumstance, controller: ControllerKind) -> RunMetrics {
    let spec = RunSpec::new(Scenario::named(scenario).expect("known"), circumstance, controller, 1)
        .expect("valid gains");
    evaluate(&spec, &mut [])
}

fn worst_recovery_s(m: &RunMetrics) -> f64 {
    m.vehicles
        .iter()
        .flat_map(|v| &v.pulses)
        .map(|p| p.recovery_s.unwrap_or(f64::INFINITY))
        .fold(0.0, f64::max)
}

fn overshoot_m(m: &RunMetrics) -> f64 {
    m.vehicles.iter().filter_map(|v| v.overshoot_m).fold(0.0, f64::max)
}

/// Measured: below 0.1 mm on both paths (H-infinity: 0.736 m).
#[test]
fn model_error_leaves_no_steady_offset_on_either_path() {
    for scenario in ["path1", "path2"] {
        for c in [Circumstance::Plus30, Circumstance::Minus30] {
            let m = fly(scenario, c, ControllerKind::HinfI);
            assert!(m.finite);
            for v in &m.vehicles {
                let e = v.rmse_after_m.expect("flown after the transient");
                assert!(e < 5e-3, "{scenario} {c} {}: {e}", v.role);
            }
        }
    }
}

/// The paper's flight tests with +20 % mass. Measured: 0.1 mm (square, helix) and 0.4 mm (the
/// eight; 15.1 mm without the attitude-rate feedforward, the cascade's lag on its tilt ramps).
#[test]
fn the_flight_tests_with_a_fifth_more_mass_stay_within_five_millimetres() {
    for scenario in ["square", "helix", "eight"] {
        let m = fly(scenario, Circumstance::Mass20, ControllerKind::HinfI);
        assert!(m.finite);
        for e in [m.leader_rmse_after_m, m.formation_rmse_after_m] {
            let e = e.expect("flown after the transient");
            assert!(e < 5e-3, "{scenario}: {e} m");
        }
    }
}

/// Measured: hinf-i recovers in 2.9 s (path1) and 2.8 s (path2) against H-infinity's 3.4 s,
/// with the same overshoot and a smaller error.
#[test]
fn pulses_are_rejected_at_least_as_fast_as_by_h_infinity_without_more_overshoot() {
    for scenario in ["path1", "path2"] {
        let h = fly(scenario, Circumstance::Disturbed, ControllerKind::Hinf);
        let i = fly(scenario, Circumstance::Disturbed, ControllerKind::HinfI);
        let (rh, ri) = (worst_recovery_s(&h), worst_recovery_s(&i));
        assert!(ri <= 1.1 * rh, "{scenario}: recovery hinf-i {ri} s, H-infinity {rh} s");
        assert!(
            overshoot_m(&i) <= overshoot_m(&h) + 1e-3,
            "{scenario}: {} {}",
            overshoot_m(&i),
            overshoot_m(&h)
        );
        assert!(i.formation_rmse_after_m < h.formation_rmse_after_m, "{scenario}");
    }
}

#[test]
fn nominal_paths_fly_as_well_as_with_h_infinity() {
    for scenario in ["path1", "path2"] {
        let h = fly(scenario, Circumstance::Nominal, ControllerKind::Hinf);
        let i = fly(scenario, Circumstance::Nominal, ControllerKind::HinfI);
        for (vh, vi) in h.vehicles.iter().zip(&i.vehicles) {
            let after = |x: Option<f64>| x.expect("flown after the transient");
            assert!(after(vi.rmse_after_m) <= after(vh.rmse_after_m) + 1e-4, "{scenario} {}", vi.role);
            assert!(after(vi.peak_after_m) <= after(vh.peak_after_m) + 1e-4, "{scenario} {}", vi.role);
        }
    }
}

/// Hover, then a -5 N push along x for 1 s: 10 m/s^2, more than the 0.7 rad tilt limit can
/// answer, so the cascade saturates for the whole push. Returns how far the vehicle then
/// overshoots to +x on its way back.
fn overshoot_after_long_push_m(controller: ControllerKind) -> f64 {
    let spec = RunSpec::new(Scenario::named("path1").expect("known"), Circumstance::Nominal, controller, 1)
        .expect("valid gains");
    let mut agent = spec.agents(false).swap_remove(0);
    let home = Vector3::new(0.0, 0.0, 1.0);
    agent.vehicle.state.p = home;
    agent.disturbance = DisturbanceModel {
        pulses: vec![ForcePulse { axis: Axis::X, start_s: 1.0, duration_s: 1.0, force_n: -5.0 }],
        ..DisturbanceModel::default()
    };
    let target = Target::hold(home, 0.0);
    let mut overshoot = 0.0f64;
    for k in 0..15_000 {
        let out = agent.step(k, &target, spec.dt_s);
        assert!(out.state.is_finite());
        if k >= 2_000 {
            overshoot = overshoot.max(out.state.p[0] - home[0]);
        }
    }
    overshoot
}

/// Measured: unprotected IBS 1.15 m, protected IBS 0.39 m, H-infinity and hinf-i none.
#[test]
fn a_long_saturation_winds_up_only_the_unprotected_integral() {
    let unprotected = overshoot_after_long_push_m(ControllerKind::IbsUnprotected);
    let protected = overshoot_after_long_push_m(ControllerKind::Ibs);
    let hinf = overshoot_after_long_push_m(ControllerKind::Hinf);
    let hinf_i = overshoot_after_long_push_m(ControllerKind::HinfI);
    eprintln!(
        "overshoot: ibs-unprotected {unprotected:.3}, ibs {protected:.3}, hinf {hinf:.3}, hinf-i {hinf_i:.3}"
    );
    assert!(unprotected > 2.0 * protected, "unprotected {unprotected} m, protected {protected} m");
    assert!(hinf_i <= hinf + 1e-3, "hinf-i {hinf_i} m, H-infinity {hinf} m");
}
