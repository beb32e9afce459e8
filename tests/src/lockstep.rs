//! The offline reference of the lockstep tests: what a lockstep run must equal, bit for bit
//! (`tests/tests/runtime_lockstep.rs`, `tests/tests/mesh_netns.rs`).

use std::collections::BTreeMap;

use sim::runner::{run, Frame, Observer};
use sim::{Circumstance, ControllerKind, RunSpec, Scenario};
use wire::{AgentState, Mode};

/// Every state of one vehicle, by step.
pub type Track = BTreeMap<u64, [f64; 12]>;

/// The states of every vehicle at every exchange step, offline (index 0 is the leader).
struct States {
    every: u64,
    tracks: Vec<Track>,
}

impl Observer for States {
    fn observe(&mut self, frame: &Frame<'_>) {
        if frame.k.is_multiple_of(self.every) {
            for (track, o) in self.tracks.iter_mut().zip(frame.outcomes) {
                track.insert(frame.k, o.state.to_array());
            }
        }
    }
}

/// The controller and circumstance a comparison flies.
#[derive(Clone, Copy)]
pub struct Flight {
    pub controller: ControllerKind,
    pub circumstance: Circumstance,
}

pub const HINF_NOMINAL: Flight =
    Flight { controller: ControllerKind::Hinf, circumstance: Circumstance::Nominal };

/// path1 flown offline by `1 + followers` vehicles with a one-step delay, exchanging every
/// `exchange_every` steps: each vehicle's state at each exchange step.
pub fn offline(flight: Flight, followers: usize, duration_s: f64, exchange_every: u64) -> Vec<Track> {
    let mut spec = RunSpec::new(
        Scenario::named("path1").expect("path1"),
        flight.circumstance,
        flight.controller,
        followers,
    )
    .expect("spec");
    spec.duration_s = duration_s;
    spec.delay_steps = 1;
    spec.exchange_every_steps = exchange_every;
    let mut states = States { every: exchange_every, tracks: vec![Track::new(); followers + 1] };
    run(&spec, &mut [&mut states]);
    states.tracks
}

/// Every agent of `mission` published exactly the offline run's exchange steps, each with the
/// offline state (agents 1..=n in order: agent 1 leads, followers 2, 3, ... take geometries
/// 0, 1, ...). Panics naming the first difference.
pub fn assert_equals_offline<'a>(
    states: impl IntoIterator<Item = &'a AgentState>,
    mission: u64,
    expected: &[Track],
) {
    let mut published = vec![Track::new(); expected.len()];
    for s in states.into_iter().filter(|s| s.mission == mission && s.mode == Mode::Flying) {
        let index = (s.agent.get() - 1) as usize;
        // An agent waiting for a tick repeats its last state as its heartbeat: the same bits.
        let again = published[index].insert(s.step, s.state);
        assert!(
            again.is_none_or(|a| a == s.state),
            "agent {} published step {} twice, differently",
            s.agent,
            s.step
        );
    }
    for (index, (got, want)) in published.iter().zip(expected).enumerate() {
        let agent = index + 1;
        let steps = |t: &Track| t.keys().copied().collect::<Vec<u64>>();
        assert_eq!(steps(got), steps(want), "agent {agent}: the published steps are the exchange steps");
        if let Some((k, s)) = got.iter().find(|(k, s)| want.get(k) != Some(s)) {
            panic!("agent {agent} at step {k}: lockstep {s:?}, offline {:?}", want[k]);
        }
    }
}
