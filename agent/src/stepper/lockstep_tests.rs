//! The lockstep clock of the stepping thread without zenoh: commands handed in directly,
//! leader samples offered into the slot, everything published kept in a `Vec` sink.

use std::sync::mpsc::sync_channel;

use super::*;
use crate::flight::tests::assignment;

const WAIT: Duration = Duration::from_millis(20);
const BEAT: Duration = Duration::from_millis(200);

/// Follower 2 of leader 1 (mission 1, epoch 1, lockstep, exchange every 10 steps), running.
fn follower() -> Stepper<Vec<Outgoing>> {
    let (_, rx) = sync_channel(1);
    let timing = Timing { heartbeat: BEAT, lockstep_wait: WAIT, exit_after_step: None };
    let mut s = Stepper::new(AgentId(2), rx, Inputs::new(AgentId(2)), Vec::new(), timing);
    s.handle(Command::Assign(Box::new(assignment(Role::Follower))));
    // What `net::Link` does with the `Follow` the assignment sent.
    s.slot.follow(s.following);
    s.handle(Command::Lifecycle { mission: 1, state: Lifecycle::Running });
    s.sink.clear();
    s
}

/// The leader's state of `step`, as it publishes it.
fn offer(s: &Stepper<Vec<Outgoing>>, step: u64) {
    let mut state = wire::AgentState { role: Role::Leader, ..wire::AgentState::at_rest(AgentId(1), 1, step) };
    state.state[0] = step as f64 * 1e-3;
    state.accel_mps2 = [0.1, 0.0, 0.0];
    s.slot.offer(&state, Instant::now());
}

fn published_steps(sink: &[Outgoing]) -> Vec<u64> {
    sink.iter()
        .filter_map(|m| if let Outgoing::State { state, .. } = m { Some(state.step) } else { None })
        .collect()
}

fn acks(sink: &[Outgoing]) -> Vec<u64> {
    sink.iter().filter_map(|m| if let Outgoing::Ack(a) = m { Some(a.step) } else { None }).collect()
}

#[test]
fn a_window_flies_on_the_samples_it_needs_then_is_acknowledged() {
    let mut s = follower();
    s.lockstep();
    assert!(s.sink.is_empty(), "nothing before a tick");
    offer(&s, 0);
    offer(&s, 10);
    s.handle(Command::Tick(ClockTick { mission: 1, epoch: 1, step: 19 }));
    s.lockstep();
    assert_eq!(published_steps(&s.sink), vec![0, 10]);
    assert_eq!(acks(&s.sink), vec![19]);
    assert_eq!(s.missed, 0, "every sample was there");
    // Step 19 flew on the sample of step 10: 9 ms old.
    assert_eq!(s.leader_age_ms, Some(9));
    let f = s.flight.as_ref().expect("flying");
    assert_eq!((f.next_k, f.horizon), (20, None));
    // A re-sent tick of the window done is acknowledged again, without a step.
    s.sink.clear();
    s.handle(Command::Tick(ClockTick { mission: 1, epoch: 1, step: 19 }));
    s.lockstep();
    assert_eq!((published_steps(&s.sink), acks(&s.sink)), (vec![], vec![19]));
}

#[test]
fn a_missing_sample_times_out_and_a_command_interrupts_the_wait_without_an_ack() {
    let mut s = follower();
    offer(&s, 0);
    s.handle(Command::Tick(ClockTick { mission: 1, epoch: 1, step: 19 }));
    s.lockstep();
    // Steps 11 to 19 need the sample of step 10, which never came: each wait timed out, and
    // the window went on and was acknowledged (the older sample is released: nothing to fly on).
    assert_eq!(s.missed, 9);
    assert_eq!(acks(&s.sink), vec![19]);
    assert_eq!(s.leader_age_ms, None);

    s.sink.clear();
    s.handle(Command::Tick(ClockTick { mission: 1, epoch: 1, step: 29 }));
    s.slot.interrupt();
    s.lockstep();
    let f = s.flight.as_ref().expect("flying");
    assert_eq!((f.next_k, f.horizon), (20, Some(29)), "interrupted before step 20, the window still due");
    assert!(acks(&s.sink).is_empty());
    assert!(s.lockstep_due());
    assert_eq!(s.missed, 9, "an interruption is not a missed deadline");
    s.slot.clear_interrupt();
    offer(&s, 10);
    offer(&s, 20);
    s.lockstep();
    assert_eq!((published_steps(&s.sink), acks(&s.sink)), (vec![20], vec![29]));
    assert_eq!(s.missed, 9);
}

#[test]
fn waiting_for_a_tick_repeats_the_last_exchange_state_every_heartbeat() {
    let mut s = follower();
    let start = Instant::now();
    s.heartbeat(start + BEAT);
    assert!(s.sink.is_empty(), "no state flown yet: nothing to repeat (and no zero-acceleration sample)");
    offer(&s, 0);
    offer(&s, 10);
    s.handle(Command::Tick(ClockTick { mission: 1, epoch: 1, step: 19 }));
    s.lockstep();
    let Some(Outgoing::State { state: last, .. }) =
        s.sink.iter().rev().find(|m| matches!(m, Outgoing::State { .. }))
    else {
        panic!("states published")
    };
    let last = last.clone();
    s.sink.clear();
    let acked = s.last_heartbeat.expect("the wait for the next tick started");
    s.heartbeat(acked + BEAT / 2);
    assert!(s.sink.is_empty(), "not before a heartbeat period");
    s.heartbeat(acked + BEAT);
    let [Outgoing::State { state, reliable: false }] = s.sink.as_slice() else { panic!("{:?}", s.sink) };
    assert_eq!(wire::AgentState { seq: last.seq, ..(**state).clone() }, *last, "the same state but its seq");
    assert!(state.seq > last.seq);
    // With a window due, the window is the news, not a repeat.
    s.sink.clear();
    s.handle(Command::Tick(ClockTick { mission: 1, epoch: 1, step: 29 }));
    s.heartbeat(acked + BEAT * 3);
    assert!(s.sink.is_empty());
}

/// A realtime leader whose process stood still for longer than `leader_timeout_ms` goes on
/// from where it stood: flying the missed steps at once would fly them blind (the soak's
/// stopped leader replayed 9.5 s of the reference onto the leader elected in its place).
#[test]
fn a_stalled_realtime_agent_skips_the_steps_it_missed() {
    let (_, rx) = sync_channel(1);
    let timing = Timing { heartbeat: BEAT, lockstep_wait: WAIT, exit_after_step: None };
    let mut s = Stepper::new(AgentId(2), rx, Inputs::new(AgentId(2)), Vec::new(), timing);
    let a = Assignment { clock: ClockMode::Realtime, duration_s: 20.0, ..assignment(Role::Leader) };
    s.handle(Command::Assign(Box::new(a)));
    s.handle(Command::Lifecycle { mission: 1, state: Lifecycle::Running });
    let t0 = s.flight.as_ref().and_then(|f| f.started).expect("started");
    // 300 ms late (a starved CPU, under the 500 ms timeout): every step is flown.
    s.realtime(t0 + Duration::from_millis(300));
    let f = s.flight.as_ref().expect("flying");
    assert_eq!(f.next_k, 301);
    let (before, k_before) = (f.agent.vehicle.state, f.next_k);
    s.sink.clear();
    // Then 5 s without a wake: one step is flown, at the current time, from where it stood.
    s.realtime(t0 + Duration::from_millis(5300));
    let f = s.flight.as_ref().expect("flying");
    assert_eq!(f.next_k, 5301, "on the wall clock again");
    assert!(published_steps(&s.sink).iter().all(|k| *k >= 5300), "no state of the missed steps");
    let moved_m = (f.agent.vehicle.state.p - before.p).norm();
    let one_step_m = 2.0 * before.v.norm() * 1e-3 + 1e-6;
    assert!(moved_m < one_step_m, "one control step from where it stood, not 5 s of flight: {moved_m} m");
    assert!(s.missed >= 1, "the stall is a missed deadline");
    assert!(k_before < 5300);
}
