//! Building the wire messages an agent publishes from the flight core's outcomes.

use plant::State;
use sim::fleet::StepOutcome;
use wire::{AgentId, AgentState, Health, Mode, Role};

/// What every published state carries besides the vehicle: who, which mission and epoch, and
/// the link health.
#[derive(Debug, Clone, Copy)]
pub struct Header {
    pub agent: AgentId,
    pub mission: u64,
    pub epoch: u64,
    pub seq: u64,
    pub role: Role,
    pub mode: Mode,
    pub health: Health,
}

/// The state published for step `k` (the state at `t_k` the controller saw, with the true
/// acceleration and yaw derivatives at `t_k`, exactly what `StepOutcome::leader_sample` gives
/// the offline followers).
pub fn from_outcome(h: &Header, k: u64, dt_s: f64, outcome: &StepOutcome) -> AgentState {
    let flying_follower = h.role == Role::Follower && h.mode == Mode::Flying;
    AgentState {
        accel_mps2: outcome.record.derivative.v.into(),
        yaw_accel_rad_s2: outcome.record.derivative.eta[2],
        thrust_n: outcome.record.applied.thrust_n,
        torque_nm: outcome.record.applied.torque_nm.into(),
        formation_error_m: flying_follower.then(|| (outcome.target.p - outcome.state.p).norm()),
        ..heartbeat(h, k, dt_s, &outcome.state)
    }
}

/// A heartbeat while not stepping (idle, waiting, done): the current state at rest-derivative
/// zero, so the coordinator sees the agent and its epoch.
pub fn heartbeat(h: &Header, k: u64, dt_s: f64, state: &State) -> AgentState {
    AgentState {
        seq: h.seq,
        time_s: k as f64 * dt_s,
        state: state.to_array(),
        yaw_rate_rad_s: state.eta[2],
        mode: h.mode,
        health: h.health,
        role: h.role,
        epoch: h.epoch,
        ..AgentState::at_rest(h.agent, h.mission, k)
    }
}
