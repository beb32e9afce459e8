//! The hand-offs between the network and the stepping thread:
//!
//! - [`LeaderSlot`]: leader samples, written by the zenoh subscriber callback and read by the
//!   stepping thread. Realtime keeps the newest [`REALTIME_KEEP`] samples (never a backlog);
//!   lockstep keeps every sample the follower has not consumed yet (bounded by
//!   [`LOCKSTEP_KEEP`]), because a lockstep tick covers several exchange periods and the
//!   leader may be a whole tick ahead: step `k` needs exactly the sample of the newest
//!   publishing step `j <= k - 1`.
//! - [`Sink`]: where the stepping thread's [`Outgoing`] messages go; `net::Link` publishes
//!   them on zenoh from the stepping thread itself, with no queue or task hop in between.
//!
//! A command for the stepping thread (assignment, tick, lifecycle) also [`LeaderSlot::interrupt`]s
//! a lockstep wait, so a follower waiting for a leader that is gone sees the new assignment at
//! once instead of after its wait timeout.
//!
//! - [`Neighbours`]: the newest state of every other agent of the prefix, for the separation
//!   check; bounded by [`MAX_NEIGHBOURS`].
//! - [`EStopLatch`]: a received e-stop, outside the bounded command queue so that a full queue
//!   can never lose it.
//! - [`InputCounters`]: payloads refused and commands dropped, for the published `Health`.
//! - [`CurrentAssignment`]: the assignment being flown, encoded, for the queryable a restarted
//!   coordinator asks (`wire::keys::Key::Current`).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use control::LeaderSample;
use nalgebra::Vector3;
use wire::{AgentId, AgentState, EStopAction, Event, Mode, TickAck};

mod neighbours;
pub use neighbours::{BeaconGate, Neighbours, MAX_NEIGHBOURS, NEIGHBOUR_MAX_SKEW_S};

/// Samples a realtime follower keeps: only the newest is ever used.
pub const REALTIME_KEEP: usize = 4;
/// Upper bound of unconsumed lockstep samples (one per exchange of a tick window; the
/// coordinator's window is far smaller). Beyond it the oldest goes, and the follower would
/// report a missed deadline rather than grow without bound.
pub const LOCKSTEP_KEEP: usize = 1 << 14;

/// One received leader sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Received {
    /// The leader's step `j`: the sample is its state at `t_j`.
    pub step: u64,
    pub sample: LeaderSample,
    /// When it arrived here (local clock): the age the hold logic looks at.
    pub at: Instant,
}

/// Whose samples a slot accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Following {
    pub leader: AgentId,
    pub mission: u64,
    /// Samples published under an older epoch (the agent was not leader yet) are ignored.
    pub epoch: u64,
    /// How many samples to keep: [`REALTIME_KEEP`] or [`LOCKSTEP_KEEP`].
    pub keep: usize,
    /// Also fetch what the leader published before the subscription existed (lockstep, a
    /// leader that changed mid-flight).
    pub backfill: bool,
}

/// What [`LeaderSlot::wait_for`] ended with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Waited {
    /// A sample of the awaited step (or later) arrived; this is the newest of a step
    /// `<= max_step` (`None` if it is no longer held).
    Ready(Option<Received>),
    /// A command for the stepping thread arrived first.
    Interrupted,
    TimedOut,
}

#[derive(Debug, Default)]
struct SlotInner {
    following: Option<Following>,
    /// Ascending by step.
    held: VecDeque<Received>,
    interrupted: bool,
}

/// The samples of one leader. A std `Mutex` is right here: the critical sections are a few
/// copies, taken from a zenoh callback and the stepping thread, never across an `.await`.
#[derive(Debug, Default)]
pub struct LeaderSlot {
    inner: Mutex<SlotInner>,
    changed: Condvar,
}

/// The sample a wire `AgentState` carries for followers (MODEL.md section 3).
pub fn sample_of(state: &AgentState) -> LeaderSample {
    let s = &state.state;
    LeaderSample {
        p: Vector3::new(s[0], s[1], s[2]),
        v: Vector3::new(s[3], s[4], s[5]),
        a: Vector3::from(state.accel_mps2),
        psi_rad: s[8],
        psi_rate_rad_s: state.yaw_rate_rad_s,
        psi_acc_rad_s2: state.yaw_accel_rad_s2,
    }
}

impl SlotInner {
    fn newest_up_to(&self, max_step: u64) -> Option<Received> {
        let n = self.held.partition_point(|r| r.step <= max_step);
        n.checked_sub(1).and_then(|i| self.held.get(i)).copied()
    }
}

impl LeaderSlot {
    fn lock(&self) -> MutexGuard<'_, SlotInner> {
        // A poisoned slot only means a panic elsewhere mid-copy; the data is plain values.
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Accept `following`'s samples from now on, forgetting everything held.
    pub fn follow(&self, following: Option<Following>) {
        let mut inner = self.lock();
        inner.following = following;
        inner.held.clear();
    }

    /// Offers a received state; kept in step order if it is from the followed leader, mission
    /// and epoch and not held yet (a leader's history and its live states may overlap).
    pub fn offer(&self, state: &AgentState, at: Instant) {
        // Heartbeats (waiting, done) carry no acceleration: only states of a step flown count.
        if !matches!(state.mode, Mode::Flying | Mode::Hold) {
            return;
        }
        let mut inner = self.lock();
        let Some(f) = inner
            .following
            .filter(|f| f.leader == state.agent && f.mission == state.mission && state.epoch >= f.epoch)
        else {
            return;
        };
        let at_index = inner.held.partition_point(|r| r.step < state.step);
        if inner.held.get(at_index).is_some_and(|r| r.step == state.step) {
            return;
        }
        inner.held.insert(at_index, Received { step: state.step, sample: sample_of(state), at });
        if inner.held.len() > f.keep.max(1) {
            inner.held.pop_front();
        }
        drop(inner);
        self.changed.notify_all();
    }

    /// The newest sample held.
    pub fn latest(&self) -> Option<Received> {
        self.lock().held.back().copied()
    }

    /// The newest sample of a step `<= max_step`.
    pub fn newest_up_to(&self, max_step: u64) -> Option<Received> {
        self.lock().newest_up_to(max_step)
    }

    /// Forgets samples of steps before `step`: lockstep never asks for them again.
    pub fn release_before(&self, step: u64) {
        let mut inner = self.lock();
        let n = inner.held.partition_point(|r| r.step < step);
        inner.held.drain(..n);
    }

    /// Wakes a [`wait_for`](Self::wait_for) in progress (or the next one) with
    /// [`Waited::Interrupted`]: a command is waiting for the stepping thread.
    pub fn interrupt(&self) {
        self.lock().interrupted = true;
        self.changed.notify_all();
    }

    /// Clears the interrupt; the stepping thread calls it before it drains its commands.
    pub fn clear_interrupt(&self) {
        self.lock().interrupted = false;
    }

    /// Waits up to `timeout` until a sample of a step `>= step` is held (lockstep), then returns
    /// the newest sample of a step `<= max_step`. Blocks the calling thread: only the stepping
    /// thread calls it, never async code.
    pub fn wait_for(&self, step: u64, max_step: u64, timeout: Duration) -> Waited {
        let deadline = Instant::now() + timeout;
        let mut inner = self.lock();
        loop {
            if inner.held.back().is_some_and(|r| r.step >= step) {
                return Waited::Ready(inner.newest_up_to(max_step));
            }
            if inner.interrupted {
                return Waited::Interrupted;
            }
            let Some(left) = deadline.checked_duration_since(Instant::now()) else { return Waited::TimedOut };
            inner =
                self.changed.wait_timeout(inner, left).unwrap_or_else(std::sync::PoisonError::into_inner).0;
        }
    }
}

/// What the stepping thread sends out.
#[derive(Debug, Clone)]
pub enum Outgoing {
    /// A state. `reliable` (lockstep): never dropped, waits for room, batched by zenoh; else
    /// (realtime): express, dropped under congestion rather than stalling the control loop.
    State {
        state: Box<AgentState>,
        reliable: bool,
    },
    Ack(TickAck),
    Event(Event),
    /// Accept and subscribe to this leader's states (`None`: no one). Sent before anything
    /// that depends on it, and applied before the next message goes out.
    Follow(Option<Following>),
}

/// The stepping thread's way out. Implementations must not block on the network except for
/// reliable (lockstep) messages, where waiting is the point.
pub trait Sink: Send {
    fn send(&mut self, msg: Outgoing);
}

/// A sink that keeps everything, for tests and offline use.
impl Sink for Vec<Outgoing> {
    fn send(&mut self, msg: Outgoing) {
        self.push(msg);
    }
}
/// The strongest e-stop received and not yet applied (`Cut` over `Land`).
#[derive(Debug, Default)]
pub struct EStopLatch(AtomicU8);

impl EStopLatch {
    pub fn set(&self, action: EStopAction) {
        let level = match action {
            EStopAction::Land => 1,
            EStopAction::Cut => 2,
        };
        self.0.fetch_max(level, Ordering::SeqCst);
    }

    /// The pending e-stop, cleared.
    pub fn take(&self) -> Option<EStopAction> {
        match self.0.swap(0, Ordering::SeqCst) {
            0 => None,
            1 => Some(EStopAction::Land),
            _ => Some(EStopAction::Cut),
        }
    }
}

/// The encoded assignment the stepping thread flies, written when it accepts one and read by
/// the `current` queryable's callback.
#[derive(Debug, Default)]
pub struct CurrentAssignment(Mutex<Option<Vec<u8>>>);

impl CurrentAssignment {
    pub fn set(&self, encoded: Vec<u8>) {
        *self.lock() = Some(encoded);
    }

    pub fn get(&self) -> Option<Vec<u8>> {
        self.lock().clone()
    }

    fn lock(&self) -> MutexGuard<'_, Option<Vec<u8>>> {
        // Replaced whole: a panic elsewhere cannot leave it half-written.
        self.0.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// What the agent's receivers refused or could not queue, totals since the start.
#[derive(Debug, Default)]
pub struct InputCounters {
    rejected: AtomicU64,
    dropped: AtomicU64,
}

impl InputCounters {
    /// A payload decoded but was refused beyond `wire::bounds` (an e-stop listing too many ids;
    /// implausible states and ids not the key's are counted by `DecodeStats::accept`).
    pub fn reject(&self, what: &str, reason: &dyn std::fmt::Display) {
        let n = self.rejected.fetch_add(1, Ordering::Relaxed) + 1;
        if n.is_power_of_two() {
            tracing::warn!(what, %reason, rejected = n, "payload refused");
        }
    }

    /// A command did not fit into the stepping thread's queue.
    pub fn drop_command(&self) {
        let n = self.dropped.fetch_add(1, Ordering::Relaxed) + 1;
        if n.is_power_of_two() {
            tracing::warn!(dropped = n, "command queue full: command dropped");
        }
    }

    pub fn rejected(&self) -> u64 {
        self.rejected.load(Ordering::Relaxed)
    }

    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mode::{Aloft, SILENT_AFTER_S};

    fn state(agent: u32, step: u64) -> AgentState {
        AgentState { time_s: 0.0, state: [step as f64; 12], ..AgentState::at_rest(AgentId(agent), 1, step) }
    }

    fn following(keep: usize) -> Option<Following> {
        Some(Following { leader: AgentId(1), mission: 1, epoch: 1, keep, backfill: false })
    }

    #[test]
    fn the_slot_keeps_only_the_followed_leader_and_the_newest_samples() {
        let slot = LeaderSlot::default();
        let now = Instant::now();
        slot.offer(&state(1, 0), now);
        assert!(slot.latest().is_none(), "not following anyone yet");
        slot.follow(following(REALTIME_KEEP));
        for step in 0..10 {
            slot.offer(&state(1, step), now);
        }
        slot.offer(&state(2, 20), now);
        slot.offer(&state(1, 3), now);
        assert_eq!(slot.latest().map(|r| r.step), Some(9));
        assert_eq!(slot.newest_up_to(7).map(|r| r.step), Some(7));
        assert_eq!(slot.newest_up_to(2), None, "older than the slot depth");
    }

    #[test]
    fn samples_of_an_older_epoch_are_ignored() {
        let slot = LeaderSlot::default();
        slot.follow(Some(Following {
            leader: AgentId(1),
            mission: 1,
            epoch: 2,
            keep: REALTIME_KEEP,
            backfill: false,
        }));
        slot.offer(&state(1, 5), Instant::now());
        assert!(slot.latest().is_none(), "published while it was not the leader yet");
        let mut newer = state(1, 6);
        newer.epoch = 2;
        slot.offer(&newer, Instant::now());
        assert_eq!(slot.latest().map(|r| r.step), Some(6));
    }

    #[test]
    fn lockstep_keeps_every_unconsumed_sample() {
        let slot = LeaderSlot::default();
        slot.follow(following(LOCKSTEP_KEEP));
        for step in (0..1000).step_by(10) {
            slot.offer(&state(1, step), Instant::now());
        }
        assert_eq!(slot.newest_up_to(15).map(|r| r.step), Some(10));
        slot.release_before(500);
        assert_eq!(slot.newest_up_to(499), None, "released");
        assert_eq!(slot.newest_up_to(509).map(|r| r.step), Some(500));
        assert_eq!(slot.newest_up_to(5000).map(|r| r.step), Some(990));
    }

    #[test]
    fn history_and_live_samples_merge_in_step_order() {
        let slot = LeaderSlot::default();
        slot.follow(following(LOCKSTEP_KEEP));
        for step in [50, 60] {
            slot.offer(&state(1, step), Instant::now());
        }
        for step in (10..=60).step_by(10) {
            slot.offer(&state(1, step), Instant::now());
        }
        let held: Vec<u64> = (0..=60)
            .filter_map(|k| slot.newest_up_to(k).map(|r| r.step))
            .filter(|s| s % 10 == 0)
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect();
        assert_eq!(held, [10, 20, 30, 40, 50, 60]);
        assert_eq!(slot.newest_up_to(35).map(|r| r.step), Some(30));
        assert_eq!(slot.latest().map(|r| r.step), Some(60));
    }

    #[test]
    fn neighbours_are_brought_to_the_asked_time_and_old_ones_skipped() {
        let n = Neighbours::new(AgentId(9));
        let mut s = state(1, 0);
        s.state = [0.0; 12];
        s.state[3] = 2.0;
        s.time_s = 1.0;
        n.offer(&s);
        n.offer(&AgentState { agent: AgentId(9), ..s.clone() });
        n.offer(&AgentState { agent: AgentId(3), time_s: 0.5, ..s.clone() });
        n.offer(&AgentState { agent: AgentId(4), mission: 2, ..s.clone() });
        let seen = n.at(1, 1.05, &aloft());
        assert_eq!(seen.len(), 1, "not itself, not too old, not another mission");
        assert_eq!(seen[0].agent, AgentId(1));
        assert!((seen[0].p[0] - 0.1).abs() < 1e-12, "moved on for 50 ms at 2 m/s");
        assert!(!seen[0].silent);
    }

    fn aloft() -> Aloft {
        Aloft::new(&wire::Failsafe::DEFAULT, 500)
    }

    #[test]
    fn a_silent_neighbour_stays_where_it_was_last_seen_while_it_may_be_aloft() {
        let n = Neighbours::new(AgentId(9));
        let mut s = state(1, 0);
        s.state = [0.0; 12];
        (s.state[2], s.state[3], s.time_s, s.mode) = (2.0, 1.0, 10.0, Mode::Flying);
        n.offer(&s);
        n.offer(&AgentState { agent: AgentId(2), mode: Mode::Landed, ..s.clone() });
        // 0.5 s + 5 s of its ladder, 2 m at 0.5 m/s and the margin: aloft until 10 + 10.5 s.
        let bound_s = aloft().bound_s(2.0);
        assert!((bound_s - 10.5).abs() < 1e-12, "{bound_s}");
        assert!(n.at(1, 11.0, &aloft()).is_empty(), "1 s behind: a lockstep window, not silence");
        for t_s in [10.0 + SILENT_AFTER_S + 0.01, 20.4] {
            let seen = n.at(1, t_s, &aloft());
            assert_eq!(seen.len(), 1, "at {t_s} s: only the one that did not land");
            assert_eq!(seen[0].agent, AgentId(1));
            assert!(seen[0].silent);
            assert_eq!(
                (seen[0].p, seen[0].v),
                (Vector3::new(0.0, 0.0, 2.0), Vector3::zeros()),
                "not moved on"
            );
        }
        assert!(n.at(1, 20.6, &aloft()).is_empty(), "longer silent than it can stay in the air");
    }

    #[test]
    fn the_last_heard_neighbour_is_per_mission_and_never_oneself() {
        let n = Neighbours::new(AgentId(9));
        let s = state(1, 0);
        assert_eq!(n.last_heard(s.mission), None, "nobody heard yet");
        n.offer(&AgentState { agent: AgentId(9), ..s.clone() });
        assert_eq!(n.last_heard(s.mission), None, "its own state does not count");
        let before = Instant::now();
        n.offer(&s);
        assert!(n.last_heard(s.mission).is_some_and(|t| t >= before));
        assert_eq!(n.last_heard(s.mission + 1), None, "another mission's agents do not count");
    }

    #[test]
    fn neighbours_are_bounded() {
        let n = Neighbours::new(AgentId(u32::MAX));
        for id in 0..(MAX_NEIGHBOURS as u32 + 10) {
            n.offer(&state(id, 0));
        }
        assert_eq!(n.at(1, 0.0, &aloft()).len(), MAX_NEIGHBOURS);
    }

    #[test]
    fn a_beacon_goes_out_every_fifty_milliseconds_and_on_every_change() {
        let mut gate = BeaconGate::default();
        let at = |time_s: f64, mode: Mode| AgentState { time_s, mode, ..state(1, 0) };
        let beacons: Vec<f64> =
            (0..=20).map(|k| f64::from(k) * 0.01).filter(|t| gate.due(&at(*t, Mode::Flying))).collect();
        assert_eq!(beacons.len(), 5, "0, 0.05, 0.10, 0.15, 0.20 s of a 100 Hz exchange: {beacons:?}");
        assert!(!gate.due(&at(0.21, Mode::Flying)));
        assert!(gate.due(&at(0.22, Mode::Hold)), "a hold goes out at once");
        assert!(gate.due(&at(0.0, Mode::Hold)), "a new flight (time went back)");
        assert!(gate.due(&AgentState { epoch: 9, ..at(0.01, Mode::Hold) }), "a new epoch");
        assert!(!gate.due(&AgentState { epoch: 9, ..at(0.01, Mode::Hold) }), "a heartbeat repeating it");
    }

    #[test]
    fn the_estop_latch_keeps_the_strongest_until_taken() {
        let l = EStopLatch::default();
        assert_eq!(l.take(), None);
        l.set(EStopAction::Cut);
        l.set(EStopAction::Land);
        assert_eq!(l.take(), Some(EStopAction::Cut));
        assert_eq!(l.take(), None);
    }

    #[test]
    fn wait_for_times_out_returns_the_sample_or_is_interrupted() {
        let slot = LeaderSlot::default();
        slot.follow(following(REALTIME_KEEP));
        assert_eq!(slot.wait_for(0, 0, Duration::from_millis(10)), Waited::TimedOut);
        slot.offer(&state(1, 0), Instant::now());
        slot.offer(&state(1, 1), Instant::now());
        assert!(
            matches!(slot.wait_for(1, 0, Duration::from_millis(10)), Waited::Ready(Some(r)) if r.step == 0)
        );
        slot.interrupt();
        assert_eq!(
            slot.wait_for(5, 4, Duration::from_secs(10)),
            Waited::Interrupted,
            "interrupt set before the wait"
        );
        slot.clear_interrupt();
        std::thread::scope(|s| {
            s.spawn(|| {
                std::thread::sleep(Duration::from_millis(20));
                slot.interrupt();
            });
            assert_eq!(
                slot.wait_for(5, 4, Duration::from_secs(10)),
                Waited::Interrupted,
                "interrupt during the wait"
            );
        });
    }
}
