//! Closed-loop behaviour of both controllers on the paper's scenarios.

use sim::metrics::RunMetrics;
use sim::runner::evaluate;
use sim::{Circumstance, ControllerKind, RunSpec, Scenario};

pub fn fly(scenario: &str, circumstance: Circumstance, controller: ControllerKind) -> RunMetrics {
    let spec = RunSpec::new(Scenario::named(scenario).expect("known"), circumstance, controller, 1).expect("valid gains");
    evaluate(&spec, &mut [])
}

#[test]
fn path1_nominal_both_controllers_hold_formation_under_5_cm() {
    for c in [ControllerKind::Hinf, ControllerKind::Ibs] {
        let m = fly("path1", Circumstance::Nominal, c);
        println!("{c}: {}", serde_json::to_string_pretty(&m).unwrap());
        assert!(m.finite);
        assert!(m.vehicles[1].peak_after_m < 0.05, "{c}: peak formation error after transient {}", m.vehicles[1].peak_after_m);
    }
}
