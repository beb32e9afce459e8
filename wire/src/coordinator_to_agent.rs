//! Published by the coordinator for the agents: each agent's assignment, and in lockstep mode
//! the clock.

use serde::{Deserialize, Serialize};

use crate::common::{ClockMode, Failsafe, Geometry, Role, WaypointReference};
use crate::ids::AgentId;

/// Controller and its gains, per axis: `[x, y, z]` for translation gains, `[phi, theta, psi]`
/// for attitude gains. Gains are final (already designed or checked by the coordinator).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ControllerSpec {
    /// 0: H-infinity law (MODEL.md section 5).
    Hinf { k_p: [f64; 3], k_v: [f64; 3], k_zeta: [f64; 3], k_eta: [f64; 3] },
    /// 1: integral backstepping (MODEL.md section 6), protected against integral windup.
    Ibs { b: [f64; 3], c: [f64; 3], k: [f64; 3], k_zeta: [f64; 3], k_eta: [f64; 3] },
    /// 2: hinf-i, H-infinity with a disturbance observer of bandwidth `observer_rad_s`
    /// (`docs/MODEL-hinf-i.md`).
    HinfI { k_p: [f64; 3], k_v: [f64; 3], k_zeta: [f64; 3], k_eta: [f64; 3], observer_rad_s: [f64; 3] },
}

/// Everything an agent needs to fly its part of a mission; published on
/// `swarm/{prefix}/agent/{id}/assignment`. A higher `epoch` replaces the previous assignment
/// (e.g. after a leader change); an agent ignores an older epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Assignment {
    pub mission: u64,
    pub epoch: u64,
    /// The agent this assignment is for.
    pub agent: AgentId,
    /// The formation's leader (the agent itself when `role` is `Leader`).
    pub leader: AgentId,
    pub role: Role,
    /// Where to fly relative to the leader; `Some` exactly for followers.
    pub geometry: Option<Geometry>,
    pub controller: ControllerSpec,
    /// Named scenario (e.g. `"path1"`): the leader's reference path; `"waypoints"` when
    /// `reference` carries the path instead.
    pub scenario: String,
    /// Initial position (m), world frame.
    pub start_position_m: [f64; 3],
    /// Initial yaw (rad); the other angles and all rates start at 0.
    pub start_yaw_rad: f64,
    /// Mission length (s).
    pub duration_s: f64,
    /// Control and integration step (s).
    pub dt_s: f64,
    pub clock: ClockMode,
    /// Sample-and-hold exchange: publish the state every N control steps (N >= 1).
    pub publish_every_steps: u32,
    /// Named circumstance (e.g. `"nominal"`, `"disturbed"`): disturbances and parameter changes.
    pub circumstance: String,
    /// A follower whose newest leader sample is older than this goes to `Mode::Hold`.
    pub leader_timeout_ms: u32,
    /// The leader's reference through waypoints; `Some` exactly when `scenario` is
    /// `"waypoints"`. Every member gets it (a follower may become the leader).
    pub reference: Option<WaypointReference>,
    /// After a reform or a re-election: the bounded-speed move from the agent's old slot to
    /// this epoch's (see [`Transition`]); `None` flies the epoch's target at once.
    pub transition: Option<Transition>,
    /// Land delay, separation, descent speed and the geofence (resolved: the coordinator has
    /// filled in the default box).
    pub failsafe: Failsafe,
}

/// Lockstep clock on `swarm/{prefix}/clock`: "compute control step `step`". The next tick comes
/// once every agent has acknowledged this one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ClockTick {
    pub mission: u64,
    pub epoch: u64,
    pub step: u64,
}

/// A bounded-speed move to the slot of a new epoch (a reform or a re-election), so that members
/// change places without crossing at full authority. The agent starts it at the step at which
/// it takes the assignment (in lockstep the same step for every agent) and moves its offset
/// `delta` from `from_delta_m` to the epoch's own on a minimum-jerk profile over `duration_s`:
/// a follower its `delta` to the new leader (then the assignment's `geometry`), the leader its
/// `delta` from its reference (then zero: target `p_ref - Rz(psi_ref) delta`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    /// `delta` at the start (m), in the leader's heading frame (SPEC section 3).
    pub from_delta_m: [f64; 3],
    /// Length of the move (s, finite and > 0).
    pub duration_s: f64,
}

impl Transition {
    /// Peak over mean speed of the minimum-jerk profile `10 t^3 - 15 t^4 + 6 t^5`.
    pub const PEAK_OVER_MEAN_SPEED: f64 = 1.875;

    /// Progress `s` in [0, 1] and its first two time derivatives (1/s, 1/s^2) `elapsed_s`
    /// after the start; 1, 0, 0 from the end on (and for a degenerate duration).
    #[must_use]
    pub fn progress(&self, elapsed_s: f64) -> (f64, f64, f64) {
        let d = self.duration_s;
        if !(d.is_finite() && d > 0.0) || elapsed_s >= d {
            return (1.0, 0.0, 0.0);
        }
        let t = (elapsed_s / d).max(0.0);
        let (t2, t3) = (t * t, t * t * t);
        let s = t3 * (10.0 - 15.0 * t + 6.0 * t2);
        let ds = 30.0 * t2 * (1.0 - t) * (1.0 - t) / d;
        let dds = 60.0 * t * (1.0 - 3.0 * t + 2.0 * t2) / (d * d);
        (s, ds, dds)
    }

    /// `delta` towards `to_delta_m` and its first two time derivatives `elapsed_s` after the
    /// start (m, m/s, m/s^2, heading frame).
    #[must_use]
    pub fn delta_at(&self, to_delta_m: [f64; 3], elapsed_s: f64) -> [[f64; 3]; 3] {
        let (s, ds, dds) = self.progress(elapsed_s);
        let mut out = [[0.0; 3]; 3];
        for i in 0..3 {
            let change = to_delta_m[i] - self.from_delta_m[i];
            out[0][i] = self.from_delta_m[i] + change * s;
            out[1][i] = change * ds;
            out[2][i] = change * dds;
        }
        out
    }
}

crate::codec::wire_messages!(Assignment => "Assignment", ClockTick => "ClockTick");

#[cfg(test)]
mod tests {
    use super::Transition;

    #[test]
    fn the_profile_starts_and_ends_at_rest_and_peaks_at_the_documented_ratio() {
        let t = Transition { from_delta_m: [2.0, 0.0, 0.0], duration_s: 4.0 };
        assert_eq!(t.progress(0.0), (0.0, 0.0, 0.0));
        assert_eq!(t.progress(4.0), (1.0, 0.0, 0.0));
        assert_eq!(t.progress(-1.0).0, 0.0);
        let (s, ds, dds) = t.progress(2.0);
        assert!((s - 0.5).abs() < 1e-12 && dds.abs() < 1e-12);
        assert!((ds * 4.0 - Transition::PEAK_OVER_MEAN_SPEED).abs() < 1e-12, "{ds}");
        let [delta, rate, _] = t.delta_at([0.0, 2.0, 0.0], 2.0);
        assert_eq!(delta, [1.0, 1.0, 0.0]);
        assert!((rate[1] + rate[0]).abs() < 1e-12 && rate[1] > 0.0);
        let degenerate = Transition { from_delta_m: [1.0; 3], duration_s: 0.0 };
        assert_eq!(degenerate.delta_at([0.0; 3], 0.0)[0], [0.0; 3], "jumps to the end");
    }
}
