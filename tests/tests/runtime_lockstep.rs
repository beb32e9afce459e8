//! (b) A lockstep run equals the offline runner with a one-step communication delay and the
//! same exchange period, within 1e-9 m on every published position sample.

use std::collections::BTreeMap;
use std::time::Duration;

use integration_tests::{block_on, serial, spec, Probe, Swarm};
use sim::runner::{run, Frame, Observer};
use sim::{Circumstance, ControllerKind, RunSpec, Scenario};
use wire::{ClockMode, EventKind, Lifecycle, Mode};

/// Positions of every vehicle at every step, offline.
struct Positions(Vec<Vec<[f64; 3]>>);

impl Observer for Positions {
    fn observe(&mut self, frame: &Frame<'_>) {
        for (i, o) in frame.outcomes.iter().enumerate() {
            self.0[i].push(o.state.p.into());
        }
    }
}

fn offline(followers: usize, duration_s: f64, exchange_every: u64) -> Vec<Vec<[f64; 3]>> {
    let mut spec = RunSpec::new(Scenario::named("path1").expect("path1"), Circumstance::Nominal, ControllerKind::Hinf, followers).expect("spec");
    spec.duration_s = duration_s;
    spec.delay_steps = 1;
    spec.exchange_every_steps = exchange_every;
    let mut positions = Positions(vec![Vec::new(); followers + 1]);
    run(&spec, &mut [&mut positions]);
    positions.0
}

fn check(probe: &Probe, mission: u64, expected: &[Vec<[f64; 3]>], every: u64) {
    let steps = expected[0].len() as u64;
    let mut seen: BTreeMap<u32, u64> = BTreeMap::new();
    let mut worst = 0.0_f64;
    for (_, s) in probe.states().iter().filter(|(_, s)| s.mission == mission && s.mode == Mode::Flying) {
        // Agents 1..=4 join in order: agent 1 leads, followers 2, 3, 4 take geometries 0, 1, 2.
        let index = (s.agent.get() - 1) as usize;
        let want = expected[index][s.step as usize];
        for axis in 0..3 {
            worst = worst.max((s.state[axis] - want[axis]).abs());
        }
        assert_eq!(s.step % every, 0, "published only on exchange steps");
        *seen.entry(s.agent.get()).or_default() += 1;
    }
    assert!(worst <= 1e-9, "lockstep deviates from offline by {worst:e} m");
    let per_agent = steps.div_ceil(every);
    for id in 1..=4 {
        assert_eq!(seen.get(&id).copied(), Some(per_agent), "agent {id} published every exchange step");
    }
}

#[test]
fn lockstep_equals_offline_with_one_step_delay() {
    let _serial = serial();
    block_on(async {
        let swarm = Swarm::start("lockstep", 4);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        for (duration_s, every) in [(3.0, 10u32), (1.0, 1)] {
            let mission = probe.start(spec(3, ClockMode::Lockstep, duration_s, every)).await;
            probe
                .wait_event(Duration::from_secs(60), "lockstep mission completes", |e| e.mission == mission && e.kind == EventKind::MissionState(Lifecycle::Completed))
                .await;
            // Completed follows the last ack, which follows the last state on the same links.
            tokio::time::sleep(Duration::from_millis(200)).await;
            check(&probe, mission, &offline(3, duration_s, u64::from(every)), u64::from(every));
        }
    });
}
