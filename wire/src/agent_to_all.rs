//! Published by every agent: its state (read by followers, the coordinator, monitors) and, in
//! lockstep mode, the acknowledgement of each clock tick.

use serde::{Deserialize, Serialize};

use crate::common::Role;
use crate::ids::AgentId;

/// What an agent is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Mode {
    /// 0: running, no assignment yet.
    Idle,
    /// 1: assigned, waiting for the mission to start (first tick, or start time).
    Waiting,
    /// 2: flying the assignment.
    Flying,
    /// 3: holding position: its leader's state is too old (a realtime leader: every member's),
    /// a neighbour is too close, or it stopped at the geofence.
    Hold,
    /// 4: mission over for this agent.
    Done,
    /// 5: descending to the ground (after a long hold, an e-stop, a land command or a
    /// geofence breach), or falling with its rotors cut.
    Landing,
    /// 6: on the ground, rotors idle; stays there until an assignment of a newer mission.
    Landed,
}

/// An agent's view of its own link health; counters are totals since the agent started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Health {
    /// Payloads received that did not decode (see [`crate::DecodeStats`]).
    pub decode_errors: u64,
    /// Control steps that could not run on time.
    pub missed_deadlines: u64,
    /// Age of the newest leader sample when this state was taken; `None` for the leader, or a
    /// follower that never heard from its leader.
    pub leader_age_ms: Option<u32>,
    /// Payloads that decoded but were refused: physically absurd or non-finite values, an
    /// agent id that differs from the key's `{id}`.
    pub rejected_payloads: u64,
    /// Commands (assignments, ticks, e-stops) dropped because the agent's bounded command queue
    /// was full.
    pub dropped_commands: u64,
}

/// Mission time between two of an agent's beacons (`Key::Beacon`, s): its states thinned for
/// the other agents' separation check, which looks 0.5 s ahead and compares states at most
/// 0.1 s apart. 20 Hz keeps a neighbour fresh for it at any exchange rate, where every agent
/// hearing every state (64 agents at 1 kHz: 4 million deliveries per second of flight) stalled.
/// Still N^2 (64 agents: 80,640 deliveries per second of flight, most of a 100 Hz lockstep
/// run's traffic); BENCHMARKS.md has what it costs.
pub const BEACON_PERIOD_S: f64 = 0.05;

/// One sample of an agent's state, published every `publish_every_steps` control steps on
/// `swarm/{prefix}/agent/{id}/state`. A follower's controller needs exactly this from its
/// leader (MODEL.md section 3: state, true acceleration, yaw rate and yaw acceleration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentState {
    pub agent: AgentId,
    pub mission: u64,
    /// Publication counter of this agent, +1 per message; gaps are lost samples.
    pub seq: u64,
    /// Control step index `k`; the sample is the state at `t_k = k dt`.
    pub step: u64,
    /// Mission time `t_k` (s).
    pub time_s: f64,
    /// `p` (m, world, z up), `v` (m/s), `zeta = (phi, theta, psi)` (rad, ZYX Euler),
    /// `eta` = Euler-angle rates (rad/s), in that order.
    pub state: [f64; 12],
    /// True acceleration `v'` (m/s^2), world frame.
    pub accel_mps2: [f64; 3],
    /// `psi'` (rad/s).
    pub yaw_rate_rad_s: f64,
    /// `psi''` (rad/s^2).
    pub yaw_accel_rad_s2: f64,
    /// Collective thrust applied over the step (N).
    pub thrust_n: f64,
    /// Body torque applied over the step (N m).
    pub torque_nm: [f64; 3],
    pub mode: Mode,
    pub health: Health,
    pub role: Role,
    /// Assignment epoch this state was computed under.
    pub epoch: u64,
    /// `|p_Fd - p_F|` (m) for a follower; `None` for the leader or when not flying.
    pub formation_error_m: Option<f64>,
}

impl AgentState {
    /// A state at rest: every number zero, no formation error, no counters; flying as the leader
    /// of epoch 1, `seq = step`, `time_s` at the system's 1 ms control step. Fixtures, benches and
    /// synthetic publishers start from it and set what they need
    /// (`AgentState { role, state, ..AgentState::at_rest(id, mission, step) }`).
    pub fn at_rest(agent: AgentId, mission: u64, step: u64) -> Self {
        AgentState {
            agent,
            mission,
            seq: step,
            step,
            time_s: step as f64 * 1e-3,
            state: [0.0; 12],
            accel_mps2: [0.0; 3],
            yaw_rate_rad_s: 0.0,
            yaw_accel_rad_s2: 0.0,
            thrust_n: 0.0,
            torque_nm: [0.0; 3],
            mode: Mode::Flying,
            health: Health::default(),
            role: Role::Leader,
            epoch: 1,
            formation_error_m: None,
        }
    }
}

/// Sent by an agent on `swarm/{prefix}/agent/{id}/ack` once it has computed `step` in lockstep
/// mode (and published its state for it, if that step publishes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct TickAck {
    pub mission: u64,
    pub agent: AgentId,
    pub step: u64,
}

crate::codec::wire_messages!(AgentState => "AgentState", TickAck => "TickAck");
