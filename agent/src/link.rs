//! The two hand-offs between the network and the stepping thread, neither of which can block
//! the control loop on the network:
//!
//! - [`LeaderSlot`]: the newest leader samples, written by the zenoh subscriber callback and
//!   read by the stepping thread. Never a backlog: it keeps the last [`SLOT_DEPTH`] samples
//!   only, because lockstep needs "the newest sample of a step `j <= k - 1`" while the leader
//!   may already have published step `k` (it can be at most one tick ahead).
//! - [`Outbox`]: a bounded queue of outgoing messages, filled with `try_send` by the stepping
//!   thread (a full queue drops the message and counts it) and drained by the async publisher.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use control::LeaderSample;
use nalgebra::Vector3;
use tokio::sync::mpsc;
use wire::{AgentId, AgentState, Event, Mode, TickAck};

/// Samples a [`LeaderSlot`] keeps (see the module docs for why more than one).
pub const SLOT_DEPTH: usize = 4;

/// One received leader sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Received {
    /// The leader's step `j`: the sample is its state at `t_j`.
    pub step: u64,
    pub sample: LeaderSample,
    /// When it arrived here (local clock): the age the hold logic looks at.
    pub at: Instant,
}

#[derive(Debug, Default)]
struct SlotInner {
    /// The agent whose samples are accepted; others (an old leader) are ignored.
    leader: Option<(AgentId, u64)>,
    newest: VecDeque<Received>,
}

/// The newest samples of one leader. A std `Mutex` is right here: the critical sections are a
/// few copies, taken from a zenoh callback and the stepping thread, never across an `.await`.
#[derive(Debug, Default)]
pub struct LeaderSlot {
    inner: Mutex<SlotInner>,
    changed: Condvar,
}

/// The sample a wire `AgentState` carries for followers (SPEC section 3).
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

impl LeaderSlot {
    fn lock(&self) -> MutexGuard<'_, SlotInner> {
        // A poisoned slot only means a panic elsewhere mid-copy; the data is plain values.
        self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Follow `leader`'s samples of `mission` from now on, forgetting everything held.
    pub fn follow(&self, leader: Option<(AgentId, u64)>) {
        let mut inner = self.lock();
        inner.leader = leader;
        inner.newest.clear();
    }

    /// Offers a received state; kept if it is from the followed leader and mission and newer
    /// than what is held.
    pub fn offer(&self, state: &AgentState, at: Instant) {
        // Heartbeats (waiting, done) carry no acceleration: only states of a step flown count.
        if !matches!(state.mode, Mode::Flying | Mode::Hold) {
            return;
        }
        let mut inner = self.lock();
        if inner.leader != Some((state.agent, state.mission)) {
            return;
        }
        if inner.newest.back().is_some_and(|r| r.step >= state.step) {
            return;
        }
        if inner.newest.len() == SLOT_DEPTH {
            inner.newest.pop_front();
        }
        inner.newest.push_back(Received { step: state.step, sample: sample_of(state), at });
        drop(inner);
        self.changed.notify_all();
    }

    /// The newest sample held.
    pub fn latest(&self) -> Option<Received> {
        self.lock().newest.back().copied()
    }

    /// The newest sample of a step `<= max_step`.
    pub fn newest_up_to(&self, max_step: u64) -> Option<Received> {
        self.lock().newest.iter().rev().find(|r| r.step <= max_step).copied()
    }

    /// Waits up to `timeout` until a sample of a step `>= step` is held (lockstep), then returns
    /// the newest sample of a step `<= max_step`; `None` on timeout. Blocks the calling thread:
    /// only the stepping thread calls it, never async code.
    pub fn wait_for(&self, step: u64, max_step: u64, timeout: Duration) -> Option<Received> {
        let deadline = Instant::now() + timeout;
        let mut inner = self.lock();
        loop {
            if inner.newest.back().is_some_and(|r| r.step >= step) {
                return inner.newest.iter().rev().find(|r| r.step <= max_step).copied();
            }
            let left = deadline.checked_duration_since(Instant::now())?;
            inner = self
                .changed
                .wait_timeout(inner, left)
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .0;
        }
    }
}

/// What the stepping thread sends out.
#[derive(Debug, Clone)]
pub enum Outgoing {
    State(Box<AgentState>),
    Ack(TickAck),
    Event(Event),
    /// Subscribe to this leader's state (`None`: to no one). Queued with the messages so the
    /// subscription is declared before anything the thread sends after it.
    Follow(Option<AgentId>),
}

/// The sending half of the outbox, owned by the stepping thread.
#[derive(Debug)]
pub struct Outbox {
    tx: mpsc::Sender<Outgoing>,
    dropped: AtomicU64,
}

impl Outbox {
    /// An outbox of `capacity` messages and the receiver the publisher task drains.
    pub fn new(capacity: usize) -> (Self, mpsc::Receiver<Outgoing>) {
        let (tx, rx) = mpsc::channel(capacity.max(1));
        (Self { tx, dropped: AtomicU64::new(0) }, rx)
    }

    /// Queues `msg` without waiting; a full (or closed) outbox drops it and counts the drop.
    pub fn send(&self, msg: Outgoing) {
        if self.tx.try_send(msg).is_err() {
            let n = self.dropped.fetch_add(1, Ordering::Relaxed) + 1;
            if n.is_power_of_two() {
                tracing::warn!(dropped = n, "outbox full: messages dropped");
            }
        }
    }

    /// Messages dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wire::{Health, Role};

    fn state(agent: u32, step: u64) -> AgentState {
        AgentState {
            agent: AgentId(agent),
            mission: 1,
            seq: step,
            step,
            time_s: 0.0,
            state: [step as f64; 12],
            accel_mps2: [0.0; 3],
            yaw_rate_rad_s: 0.0,
            yaw_accel_rad_s2: 0.0,
            thrust_n: 0.0,
            torque_nm: [0.0; 3],
            mode: Mode::Flying,
            health: Health { decode_errors: 0, missed_deadlines: 0, leader_age_ms: None },
            role: Role::Leader,
            epoch: 1,
            formation_error_m: None,
        }
    }

    #[test]
    fn the_slot_keeps_only_the_followed_leader_and_the_newest_samples() {
        let slot = LeaderSlot::default();
        let now = Instant::now();
        slot.offer(&state(1, 0), now);
        assert!(slot.latest().is_none(), "not following anyone yet");
        slot.follow(Some((AgentId(1), 1)));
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
    fn wait_for_times_out_and_returns_when_the_sample_is_there() {
        let slot = LeaderSlot::default();
        slot.follow(Some((AgentId(1), 1)));
        assert!(slot.wait_for(0, 0, Duration::from_millis(10)).is_none());
        slot.offer(&state(1, 0), Instant::now());
        slot.offer(&state(1, 1), Instant::now());
        assert_eq!(slot.wait_for(1, 0, Duration::from_millis(10)).map(|r| r.step), Some(0));
    }

    #[test]
    fn a_full_outbox_counts_drops() {
        let (outbox, _rx) = Outbox::new(1);
        outbox.send(Outgoing::Ack(TickAck { mission: 1, agent: AgentId(1), step: 0 }));
        outbox.send(Outgoing::Ack(TickAck { mission: 1, agent: AgentId(1), step: 1 }));
        assert_eq!(outbox.dropped(), 1);
    }
}
