//! What an agent refuses before anything reaches its controller: states that are not finite
//! or not physically a quadrotor, and payloads whose agent id is not the `{id}` of their key.
//! Refusals are counted ([`crate::link::InputCounters`]) and published in `Health`.
//!
//! Bounds (WIRE.md section 4): every float finite; `|p| <= 1e5 m`, `|v| <= 100 m/s`,
//! `|roll|, |pitch| <= pi`, Euler rates `<= 100 rad/s`, `|a| <= 1000 m/s^2` per axis.

use wire::keys::Key;
use wire::{AgentId, AgentState};

pub const MAX_POSITION_M: f64 = 1e5;
pub const MAX_SPEED_MPS: f64 = 100.0;
pub const MAX_TILT_RAD: f64 = std::f64::consts::PI;
pub const MAX_RATE_RAD_S: f64 = 100.0;
pub const MAX_ACCEL_MPS2: f64 = 1000.0;

/// Why a payload was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refused {
    #[error("{field} = {value} is not finite or beyond {bound}")]
    Implausible { field: &'static str, value: f64, bound: f64 },
    #[error("payload names agent {payload}, its key {key}")]
    WrongAgent { key: AgentId, payload: AgentId },
}

fn check(field: &'static str, values: &[f64], bound: f64) -> Result<(), Refused> {
    match values.iter().find(|v| !(v.is_finite() && v.abs() <= bound)) {
        Some(&value) => Err(Refused::Implausible { field, value, bound }),
        None => Ok(()),
    }
}

/// A state a follower may fly after (leader) or compare with (neighbour).
pub fn plausible_state(s: &AgentState) -> Result<(), Refused> {
    let x = &s.state;
    check("time_s", &[s.time_s], f64::MAX)?;
    check("p_m", &x[0..3], MAX_POSITION_M)?;
    check("v_mps", &x[3..6], MAX_SPEED_MPS)?;
    check("roll_pitch_rad", &x[6..8], MAX_TILT_RAD)?;
    check("yaw_rad", &x[8..9], f64::MAX)?;
    check("eta_rad_s", &x[9..12], MAX_RATE_RAD_S)?;
    check("accel_mps2", &s.accel_mps2, MAX_ACCEL_MPS2)?;
    check("yaw_rate_rad_s", &[s.yaw_rate_rad_s], MAX_RATE_RAD_S)?;
    check("yaw_accel_rad_s2", &[s.yaw_accel_rad_s2], f64::MAX)
}

/// The payload's agent equals the `{id}` of the key it arrived on (a key without an id passes).
pub fn key_agent(key: &str, payload: AgentId) -> Result<(), Refused> {
    match key.parse::<Key>().ok().and_then(|k| k.agent()) {
        Some(key) if key != payload => Err(Refused::WrongAgent { key, payload }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use wire::{Health, Mode, Role};

    fn state() -> AgentState {
        AgentState {
            agent: AgentId(1),
            mission: 1,
            seq: 0,
            step: 0,
            time_s: 0.0,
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

    #[test]
    fn non_finite_or_absurd_states_are_refused() {
        assert_eq!(plausible_state(&state()), Ok(()));
        for (i, bad) in [(0, f64::NAN), (2, 2e5), (4, f64::INFINITY), (7, 4.0), (11, -1e3)] {
            let mut s = state();
            s.state[i] = bad;
            assert!(plausible_state(&s).is_err(), "state[{i}] = {bad}");
        }
        let mut s = state();
        s.accel_mps2[2] = f64::NEG_INFINITY;
        assert!(plausible_state(&s).is_err());
    }

    #[test]
    fn the_payload_agent_must_be_the_keys() {
        assert_eq!(key_agent("swarm/p/agent/1/state", AgentId(1)), Ok(()));
        assert_eq!(
            key_agent("swarm/p/agent/2/state", AgentId(1)),
            Err(Refused::WrongAgent { key: AgentId(2), payload: AgentId(1) })
        );
        assert_eq!(key_agent("swarm/p/estop", AgentId(1)), Ok(()));
    }
}
