//! A lockstep waypoint mission with explicit H-infinity gains equals the offline runner with a
//! one-step delay (every published sample's 12 states `==` the offline run's at its step): the waypoint reference and the
//! gains travel to the agents as planned. Kept apart from `runtime_lockstep.rs` (path1, the
//! default design) so each file stays small.

use std::time::Duration;

use integration_tests::{block_on, last_published_step, serial, spec, Probe, Swarm};
use sim::runner::{run, Frame, Observer};
use sim::{Circumstance, ControllerKind, RunSpec, Scenario};
use wire::{ClockMode, EventKind, HinfGainSet, Lifecycle, Mode, WaypointReference};

/// The published samples that differ from the offline run at their step, as `(agent, step)`,
/// and the number of samples compared.
struct Deviation<'a> {
    published: &'a [wire::AgentState],
    differing: Vec<(u32, u64)>,
    compared: usize,
}

impl Observer for Deviation<'_> {
    fn observe(&mut self, frame: &Frame<'_>) {
        // Agents 1..=4 join in order: agent 1 leads, followers 2, 3, 4 take geometries 0, 1, 2.
        for s in self.published.iter().filter(|s| s.step == frame.k) {
            if frame.outcomes[(s.agent.get() - 1) as usize].state.to_array() != s.state {
                self.differing.push((s.agent.get(), s.step));
            }
            self.compared += 1;
        }
    }
}

#[test]
fn a_waypoint_mission_with_explicit_gains_equals_offline() {
    let _serial = serial();
    let points_m = vec![[0.0, 0.0, 0.5], [1.5, 0.5, 1.0], [1.5, 2.0, 1.5]];
    // Admissible for the default design, but not the designed gains: they must travel as given.
    let gains = HinfGainSet { k_p: [5.0; 3], k_v: [5.0; 3], k_zeta: [3.0; 3], k_eta: [1.0; 3] };
    let (duration_s, every) = (3.0, 10u32);
    block_on(async {
        let swarm = Swarm::start("lockstep-wp", 4);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        let mut mission_spec = spec(3, ClockMode::Lockstep, duration_s, every);
        mission_spec.scenario = "waypoints".into();
        mission_spec.reference = Some(WaypointReference { points_m: points_m.clone(), cruise_mps: 1.0 });
        mission_spec.hinf_gains = Some(gains);
        let mission = probe.start(mission_spec).await;
        probe
            .wait_event(Duration::from_secs(60), "waypoint mission completes", |e| {
                e.mission == mission && e.kind == EventKind::MissionState(Lifecycle::Completed)
            })
            .await;
        probe.until_published(mission, &[1, 2, 3, 4], last_published_step(duration_s, every)).await;

        let mut offline = RunSpec::new(
            Scenario::waypoints(&points_m, 1.0).expect("waypoints"),
            Circumstance::Nominal,
            ControllerKind::Hinf,
            3,
        )
        .expect("spec");
        offline.hinf_gains = control::HinfGains {
            k_p: gains.k_p.into(),
            k_v: gains.k_v.into(),
            k_zeta: gains.k_zeta.into(),
            k_eta: gains.k_eta.into(),
        };
        offline.duration_s = duration_s;
        offline.delay_steps = 1;
        offline.exchange_every_steps = u64::from(every);
        let published: Vec<wire::AgentState> = probe
            .states()
            .into_iter()
            .map(|(_, s)| s)
            .filter(|s| s.mission == mission && s.mode == Mode::Flying)
            .collect();
        let mut deviation = Deviation { published: &published, differing: Vec::new(), compared: 0 };
        run(&offline, &mut [&mut deviation]);
        let per_agent = offline.steps().div_ceil(u64::from(every)) as usize;
        assert_eq!(deviation.compared, 4 * per_agent, "every agent published every exchange step");
        assert!(
            deviation.differing.is_empty(),
            "{} samples differ from offline, the first (agent, step) {:?}",
            deviation.differing.len(),
            deviation.differing.first()
        );
        // The leader really flew the waypoint path: it left the first point towards the second.
        let leader_last =
            published.iter().filter(|s| s.agent.get() == 1).max_by_key(|s| s.step).expect("leader states");
        assert!(leader_last.state[0] > 0.01 && leader_last.state[2] > 0.5, "{:?}", &leader_last.state[..3]);
    });
}
