//! Small types shared by messages of several directions.
//!
//! Enum variants are encoded by their position: never reorder them, only append (and bump
//! [`crate::SCHEMA_VERSION`]).

use serde::{Deserialize, Serialize};

/// An agent's role in the formation for the current epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Role {
    /// 0: tracks the scenario's reference path.
    Leader,
    /// 1: tracks a geometry relative to the leader's published state.
    Follower,
    /// 2: known to the coordinator but not part of the running formation.
    Unassigned,
}

impl Role {
    /// The lower-case name the JSON documents of the system use (metrics, the web API).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Role::Leader => "leader",
            Role::Follower => "follower",
            Role::Unassigned => "unassigned",
        }
    }
}

/// How simulated time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ClockMode {
    /// 0: agents step only on the coordinator's `ClockTick` and acknowledge each one
    /// (`TickAck`); reproducible, and reproducible offline with the matching delay.
    Lockstep,
    /// 1: agents step on their own wall-clock timer at `dt_s`.
    Realtime,
}

/// Lifecycle of a mission, as the coordinator sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Lifecycle {
    /// 0: accepted, not yet handed out.
    Created,
    /// 1: assignments published, waiting for every agent to report.
    Assigning,
    /// 2: flying.
    Running,
    /// 3: ran for its whole duration.
    Completed,
    /// 4: stopped by a request or lost beyond recovery.
    Aborted,
}

/// Where a follower flies relative to its leader (MODEL.md section 3):
/// `delta = d [cos rho cos sigma, cos rho sin sigma, sin rho]`, `p_Fd = p_L - Rz(psi_L) delta`.
/// `delta` points from the follower to the leader, so `rho < 0` puts the follower above.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Geometry {
    /// Distance follower to leader (m).
    pub d_m: f64,
    /// Elevation of `delta` above the leader's heading plane (rad).
    pub rho_rad: f64,
    /// Azimuth of `delta` from the leader's heading (rad).
    pub sigma_rad: f64,
}

#[cfg(feature = "control")]
impl From<Geometry> for control::Geometry {
    fn from(g: Geometry) -> Self {
        Self { d_m: g.d_m, rho_rad: g.rho_rad, sigma_rad: g.sigma_rad }
    }
}

#[cfg(feature = "control")]
impl From<control::Geometry> for Geometry {
    fn from(g: control::Geometry) -> Self {
        Self { d_m: g.d_m, rho_rad: g.rho_rad, sigma_rad: g.sigma_rad }
    }
}

/// A leader reference through waypoints (instead of a named scenario): a rest of 2 s on the
/// first point, then one minimum-jerk straight segment per pair of points, peaking at
/// `cruise_mps` (`sim::Reference::through_waypoints`, heading 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaypointReference {
    /// At least two points `[x, y, z]` (m, world frame, z up).
    pub points_m: Vec<[f64; 3]>,
    /// Peak speed on each segment (m/s, > 0).
    pub cruise_mps: f64,
}

/// What an agent does once it has stopped at the geofence boundary.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum BreachAction {
    /// 0: stay at the boundary (`Mode::Hold`) until a new assignment moves the target inside.
    Hold,
    /// 1: land where it stopped.
    Land,
    /// 2: land, and the coordinator aborts the mission (every member lands).
    Abort,
}

/// A box in the world frame an agent must not leave (m, z up). Bounds: finite, `min_m < max_m`
/// on every axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Geofence {
    /// Lowest corner `[x, y, z]` (m).
    pub min_m: [f64; 3],
    /// Highest corner `[x, y, z]` (m).
    pub max_m: [f64; 3],
    pub on_breach: BreachAction,
}

/// The failsafe parameters of a mission (README, failsafe table). The defaults are
/// [`Failsafe::DEFAULT`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Failsafe {
    /// Time in `Mode::Hold` after which an agent lands (ms, >= 1).
    pub land_after_ms: u32,
    /// A neighbour predicted closer than this makes an agent hold (m, > 0).
    pub min_separation_m: f64,
    /// Descent speed while landing (m/s, in (0, 5]).
    pub land_speed_mps: f64,
    /// `None` in a `MissionSpec`: a generous box around the reference (the coordinator fills
    /// it in). `None` in an `Assignment`: no fence.
    pub geofence: Option<Geofence>,
}

impl Failsafe {
    /// PX4's land delay after a hold is 5 s (`COM_OF_LOSS_T` + hold); 0.3 m is the formation
    /// planner's minimum separation; 0.5 m/s lands gently (PX4 `MPC_LAND_SPEED` 0.7 m/s).
    pub const DEFAULT: Self =
        Self { land_after_ms: 5000, min_separation_m: 0.3, land_speed_mps: 0.5, geofence: None };
}

impl Default for Failsafe {
    fn default() -> Self {
        Self::DEFAULT
    }
}
