//! Bounds on every number that enters a process from outside, and the checks that apply them.
//! Shared by every receiver (coordinator, web, agents), so one constant is one documented
//! limit everywhere (`WIRE.md` section "Bounds", README, the web's OpenAPI document).
//!
//! Postcard cannot carry a value that does not fit its field's type, so what is left to bound
//! is what a type admits but no process should act on: non-finite or enormous floats (they end
//! up in `Duration`s, step counts, allocations, controllers), counts that size allocations, and
//! strings. A check returns a [`BoundError`] naming the field; receivers count it
//! ([`crate::DecodeStats::accept`]) and drop the message, or refuse the request with it.
//!
//! Semantic rules (Theorem 2, minimum separation, known names, the live roster) stay with the
//! flight core and the coordinator; these checks only guarantee that those rules, and every
//! conversion after them, see numbers in a sane range.

use std::f64::consts::PI;

use crate::agent_to_all::{AgentState, TickAck};
use crate::client_to_coordinator::{
    FormationSpec, HinfGainSet, HinfWeights, IbsGainSet, MissionReply, MissionRequest, MissionSpec,
};
use crate::common::{Failsafe, Geometry, WaypointReference};
use crate::coordinator_to_agent::{Assignment, ClockTick, ControllerSpec};
use crate::coordinator_to_all::{Event, EventKind};
use crate::ids::AgentId;
use crate::keys::Key;

/// Longest mission (s): a day. Mission durations (requested or resulting from a waypoint
/// path) are finite, > 0 and at most this.
pub const MAX_DURATION_S: f64 = 86_400.0;
/// Smallest and largest control step an assignment may carry (s). The coordinator always sends
/// 1 ms; the upper end is the flight core's stability limit (`sim::config`).
pub const MIN_DT_S: f64 = 1e-5;
pub const MAX_DT_S: f64 = 0.02;
/// Most control steps of any mission (`MAX_DURATION_S / MIN_DT_S`): bounds tick and ack steps.
pub const MAX_STEPS: u64 = 8_640_000_000;
/// Most followers of one mission (the flight core's `sim::config::MAX_FOLLOWERS`).
pub const MAX_FOLLOWERS: u32 = 256;
/// Most agents a roster keeps (coordinator roster, web telemetry): liveliness tokens or
/// states of further ids are dropped and counted.
pub const MAX_AGENTS: usize = 1024;
/// Largest sample-and-hold exchange period (control steps): 10 s at 1 ms.
pub const MAX_PUBLISH_EVERY_STEPS: u32 = 10_000;
/// Most points of a waypoint reference.
pub const MAX_WAYPOINTS: usize = 1_000;
/// Largest waypoint coordinate (m, each axis).
pub const MAX_COORDINATE_M: f64 = 10_000.0;
/// Cruise speed range of a waypoint reference (m/s); the upper end is the flight core's
/// `sim::reference::MAX_CRUISE_MPS`.
pub const MIN_CRUISE_MPS: f64 = 0.01;
pub const MAX_CRUISE_MPS: f64 = 5.0;
/// Largest formation distance or shape spacing (m).
pub const MAX_SPACING_M: f64 = 1_000.0;
/// Largest magnitude of a formation angle, a start yaw (rad): two turns, because a formation
/// spread around the leader adds up to a full turn to its base angle (found by fuzzing).
pub const MAX_ANGLE_RAD: f64 = 4.0 * PI;
/// Range of the H-infinity attenuation level gamma (the flight core requires > 1). From 1.01
/// up, the Theorem 2 design from weights within [`MAX_GAIN`] stays within [`MAX_GAIN`] too
/// (`a = gamma^2 / (gamma^2 - 1) <= 50.8`); closer to 1 the designed gains explode.
pub const MIN_GAMMA: f64 = 1.01;
pub const MAX_GAMMA: f64 = 1_000.0;
/// Largest weight W1..W4 or gain of any controller (each axis; the core requires > 0).
pub const MAX_GAIN: f64 = 10_000.0;
/// hinf-i's observer bandwidth L (rad/s): beyond it the observer only follows the attitude
/// loop's transients.
pub const MAX_OBSERVER_RAD_S: f64 = 1_000.0;
/// Longest name (scenario, controller, circumstance, shape), in bytes.
pub const MAX_NAME_LEN: usize = 64;
/// Longest leader timeout an assignment may carry (ms).
pub const MAX_LEADER_TIMEOUT_MS: u32 = 60_000;
/// Longest `metrics_json` of a `Completed` event, and longest refusal reason (bytes).
pub const MAX_TEXT_LEN: usize = 1 << 20;

/// What a published [`AgentState`] may claim and still be a quadrotor: beyond these it is a
/// diverged simulation or a forgery, and no follower flies after it.
pub const MAX_POSITION_M: f64 = 100_000.0;
pub const MAX_SPEED_MPS: f64 = 100.0;
/// Roll and pitch magnitude (rad).
pub const MAX_TILT_RAD: f64 = PI;
/// Yaw magnitude (rad): yaw is not wrapped, so a long mission may turn many times.
pub const MAX_YAW_RAD: f64 = 1e6;
pub const MAX_ANGULAR_RATE_RAD_S: f64 = 100.0;
pub const MAX_ACCEL_MPS2: f64 = 1_000.0;
pub const MAX_ANGULAR_ACCEL_RAD_S2: f64 = 10_000.0;
pub const MAX_THRUST_N: f64 = 1_000.0;
pub const MAX_TORQUE_NM: f64 = 100.0;
/// Latest mission time a state or event may carry (s): a day and an hour of slack.
/// Longest hold before landing a mission may ask for (ms): an hour.
pub const MAX_LAND_AFTER_MS: u32 = 3_600_000;
/// Largest minimum separation a mission may ask for (m).
pub const MAX_SEPARATION_M: f64 = 100.0;
/// Fastest descent a mission may ask for while landing (m/s).
pub const MAX_LAND_SPEED_MPS: f64 = 5.0;
pub const MAX_TIME_S: f64 = MAX_DURATION_S + 3_600.0;

/// A value outside its documented bound: `field` is the path of the value in the message
/// (`formation.Explicit[3].d_m`), `reason` says what was expected and what came.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct BoundError {
    pub field: String,
    pub reason: String,
}

fn fail(field: impl Into<String>, reason: String) -> BoundError {
    BoundError { field: field.into(), reason }
}

/// A refused number as a person reads it: `1e300` rather than its 301 digits.
fn shown(x: f64) -> String {
    if x.is_finite() && x != 0.0 && !(1e-6..1e15).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        x.to_string()
    }
}

/// How far ahead of a receiver's wall clock a mission number may lie (ms). Mission numbers are
/// the coordinator's wall clock in ms when the mission was created (WIRE.md section 7), so a
/// later one is forged or comes from a clock a day wrong; an agent that took one would ignore
/// every real mission after it (they all have smaller numbers).
pub const MAX_MISSION_AHEAD_MS: u64 = 86_400_000;

/// A mission number plausible for a receiver whose wall clock reads `now_unix_ms`.
pub fn mission_number(field: &str, mission: u64, now_unix_ms: u64) -> Result<(), BoundError> {
    let latest = now_unix_ms.saturating_add(MAX_MISSION_AHEAD_MS);
    if mission <= latest {
        Ok(())
    } else {
        Err(fail(
            field,
            format!("mission number {mission} lies more than 24 h ahead of this clock ({now_unix_ms} ms)"),
        ))
    }
}

/// The rule of [`within`].
fn inside(x: f64, min: f64, max: f64) -> bool {
    x.is_finite() && (min..=max).contains(&x)
}

/// `x` finite and in `[min, max]`.
pub fn within(field: &str, x: f64, min: f64, max: f64) -> Result<f64, BoundError> {
    if inside(x, min, max) {
        Ok(x)
    } else {
        Err(fail(field, format!("must be a finite number in [{min}, {max}], got {}", shown(x))))
    }
}

/// `x` finite, > 0 and at most `max`.
pub fn positive(field: &str, x: f64, max: f64) -> Result<f64, BoundError> {
    if x.is_finite() && x > 0.0 && x <= max {
        Ok(x)
    } else {
        Err(fail(field, format!("must be a finite number in (0, {max}], got {}", shown(x))))
    }
}

/// `|x| <= max` for finite `x`.
pub fn magnitude(field: &str, x: f64, max: f64) -> Result<f64, BoundError> {
    within(field, x, -max, max)
}

/// A mission duration (s): finite, > 0, at most [`MAX_DURATION_S`].
pub fn duration_s(field: &str, x: f64) -> Result<f64, BoundError> {
    positive(field, x, MAX_DURATION_S)
}

/// `n` in `[min, max]`.
pub fn count(field: &str, n: usize, min: usize, max: usize) -> Result<usize, BoundError> {
    if (min..=max).contains(&n) {
        Ok(n)
    } else {
        Err(fail(field, format!("must be between {min} and {max}, got {n}")))
    }
}

/// A name of at most [`MAX_NAME_LEN`] bytes (whether it is known is the receiver's rule).
pub fn name(field: &str, s: &str) -> Result<(), BoundError> {
    if s.len() <= MAX_NAME_LEN {
        Ok(())
    } else {
        Err(fail(field, format!("must be at most {MAX_NAME_LEN} bytes, got {}", s.len())))
    }
}

fn axes(field: &str, v: &[f64; 3], max: f64) -> Result<(), BoundError> {
    for (i, x) in v.iter().enumerate() {
        element(field, i, *x, max)?;
    }
    Ok(())
}

/// [`magnitude`] of `field[i]`, whose name is spelled out only when the check fails: this runs
/// for every element of every state a process receives (a `format!` each was most of the
/// check's cost).
fn element(field: &str, i: usize, x: f64, max: f64) -> Result<(), BoundError> {
    if inside(x, -max, max) {
        Ok(())
    } else {
        magnitude(&format!("{field}[{i}]"), x, max).map(drop)
    }
}

fn text(field: &str, s: &str) -> Result<(), BoundError> {
    count(field, s.len(), 0, MAX_TEXT_LEN).map(drop)
}

/// A follower geometry: distance in (0, [`MAX_SPACING_M`]], angles within [`MAX_ANGLE_RAD`].
pub fn geometry(field: &str, g: &Geometry) -> Result<(), BoundError> {
    positive(&format!("{field}.d_m"), g.d_m, MAX_SPACING_M)?;
    magnitude(&format!("{field}.rho_rad"), g.rho_rad, MAX_ANGLE_RAD)?;
    magnitude(&format!("{field}.sigma_rad"), g.sigma_rad, MAX_ANGLE_RAD)?;
    Ok(())
}

/// A formation: a shape's name and spacing, or at most [`MAX_FOLLOWERS`] geometries.
pub fn formation(field: &str, f: &FormationSpec) -> Result<(), BoundError> {
    match f {
        FormationSpec::Shape { name: n, spacing_m } => {
            name(&format!("{field}.name"), n)?;
            positive(&format!("{field}.spacing_m"), *spacing_m, MAX_SPACING_M)?;
        }
        FormationSpec::Explicit(list) => {
            count(&format!("{field}.Explicit"), list.len(), 0, MAX_FOLLOWERS as usize)?;
            for (i, g) in list.iter().enumerate() {
                geometry(&format!("{field}.Explicit[{i}]"), g)?;
            }
        }
    }
    Ok(())
}

/// A waypoint reference: 2 to [`MAX_WAYPOINTS`] points within [`MAX_COORDINATE_M`], cruise
/// speed in [[`MIN_CRUISE_MPS`], [`MAX_CRUISE_MPS`]].
pub fn waypoints(field: &str, r: &WaypointReference) -> Result<(), BoundError> {
    count(&format!("{field}.points_m"), r.points_m.len(), 2, MAX_WAYPOINTS)?;
    for (i, p) in r.points_m.iter().enumerate() {
        axes(&format!("{field}.points_m[{i}]"), p, MAX_COORDINATE_M)?;
    }
    within(&format!("{field}.cruise_mps"), r.cruise_mps, MIN_CRUISE_MPS, MAX_CRUISE_MPS)?;
    Ok(())
}

fn gains(field: &str, named: &[(&str, &[f64; 3])]) -> Result<(), BoundError> {
    for (n, v) in named {
        axes(&format!("{field}.{n}"), v, MAX_GAIN)?;
    }
    Ok(())
}

fn hinf_weights(w: &HinfWeights) -> Result<(), BoundError> {
    gains("weights", &[("w1", &w.w1), ("w2", &w.w2), ("w3", &w.w3), ("w4", &w.w4)])
}

fn hinf_gains(g: &HinfGainSet) -> Result<(), BoundError> {
    gains("hinf_gains", &[("k_p", &g.k_p), ("k_v", &g.k_v), ("k_zeta", &g.k_zeta), ("k_eta", &g.k_eta)])
}

fn ibs_gains(g: &IbsGainSet) -> Result<(), BoundError> {
    gains("ibs_gains", &[("b", &g.b), ("c", &g.c), ("k", &g.k)])
}

/// Every number and string of a mission request within its bound. Checked by the coordinator
/// before anything is planned or allocated; the web checks the same before it asks.
pub fn mission_spec(s: &MissionSpec) -> Result<(), BoundError> {
    name("scenario", &s.scenario)?;
    name("controller", &s.controller)?;
    name("circumstance", &s.circumstance)?;
    if let Some(gamma) = s.gamma {
        within("gamma", gamma, MIN_GAMMA, MAX_GAMMA)?;
    }
    formation("formation", &s.formation)?;
    count("followers", s.followers as usize, 1, MAX_FOLLOWERS as usize)?;
    if let Some(d) = s.duration_s {
        duration_s("duration_s", d)?;
    }
    count("publish_every_steps", s.publish_every_steps as usize, 1, MAX_PUBLISH_EVERY_STEPS as usize)?;
    if let Some(r) = &s.reference {
        waypoints("reference", r)?;
    }
    if let Some(w) = &s.weights {
        hinf_weights(w)?;
    }
    if let Some(g) = &s.hinf_gains {
        hinf_gains(g)?;
    }
    if let Some(g) = &s.ibs_gains {
        ibs_gains(g)?;
    }
    if let Some(f) = &s.failsafe {
        failsafe("failsafe", f)?;
    }
    if let Some(l) = &s.observer_rad_s {
        for (axis, x) in ["x", "y", "z"].iter().zip(l) {
            positive(&format!("observer_rad_s.{axis}"), *x, MAX_OBSERVER_RAD_S)?;
        }
    }
    Ok(())
}

/// Failsafe parameters: a hold delay in `1..=MAX_LAND_AFTER_MS`, a separation and a descent
/// speed in `(0, max]`, and a geofence with finite corners, `min_m < max_m` on every axis.
pub fn failsafe(field: &str, f: &Failsafe) -> Result<(), BoundError> {
    count(&format!("{field}.land_after_ms"), f.land_after_ms as usize, 1, MAX_LAND_AFTER_MS as usize)?;
    positive(&format!("{field}.min_separation_m"), f.min_separation_m, MAX_SEPARATION_M)?;
    positive(&format!("{field}.land_speed_mps"), f.land_speed_mps, MAX_LAND_SPEED_MPS)?;
    if let Some(g) = &f.geofence {
        axes(&format!("{field}.geofence.min_m"), &g.min_m, MAX_POSITION_M)?;
        axes(&format!("{field}.geofence.max_m"), &g.max_m, MAX_POSITION_M)?;
        if (0..3).any(|i| g.min_m[i] >= g.max_m[i]) {
            return Err(fail(format!("{field}.geofence"), "needs min_m < max_m on every axis".into()));
        }
    }
    Ok(())
}

/// A controller's final gains: finite, each within [`MAX_GAIN`].
pub fn controller(c: &ControllerSpec) -> Result<(), BoundError> {
    match c {
        ControllerSpec::Hinf { k_p, k_v, k_zeta, k_eta } => {
            gains("controller.Hinf", &[("k_p", k_p), ("k_v", k_v), ("k_zeta", k_zeta), ("k_eta", k_eta)])
        }
        ControllerSpec::HinfI { k_p, k_v, k_zeta, k_eta, observer_rad_s } => gains(
            "controller.HinfI",
            &[
                ("k_p", k_p),
                ("k_v", k_v),
                ("k_zeta", k_zeta),
                ("k_eta", k_eta),
                ("observer_rad_s", observer_rad_s),
            ],
        ),
        ControllerSpec::Ibs { b, c, k, k_zeta, k_eta } => {
            gains("controller.Ibs", &[("b", b), ("c", c), ("k", k), ("k_zeta", k_zeta), ("k_eta", k_eta)])
        }
    }
}

/// An assignment an agent may fly: every float finite and bounded, at most [`MAX_STEPS`]
/// steps, a leader timeout in `1..=MAX_LEADER_TIMEOUT_MS`.
pub fn assignment(a: &Assignment) -> Result<(), BoundError> {
    if let Some(g) = &a.geometry {
        geometry("geometry", g)?;
    }
    controller(&a.controller)?;
    name("scenario", &a.scenario)?;
    name("circumstance", &a.circumstance)?;
    axes("start_position_m", &a.start_position_m, MAX_POSITION_M)?;
    magnitude("start_yaw_rad", a.start_yaw_rad, MAX_ANGLE_RAD)?;
    duration_s("duration_s", a.duration_s)?;
    within("dt_s", a.dt_s, MIN_DT_S, MAX_DT_S)?;
    count("publish_every_steps", a.publish_every_steps as usize, 1, MAX_PUBLISH_EVERY_STEPS as usize)?;
    count("leader_timeout_ms", a.leader_timeout_ms as usize, 1, MAX_LEADER_TIMEOUT_MS as usize)?;
    if let Some(r) = &a.reference {
        waypoints("reference", r)?;
    }
    failsafe("failsafe", &a.failsafe)?;
    if let Some(t) = &a.transition {
        axes("transition.from_delta_m", &t.from_delta_m, MAX_POSITION_M)?;
        duration_s("transition.duration_s", t.duration_s)?;
    }
    Ok(())
}

/// Whether a state is physically plausible (see [`MAX_POSITION_M`] and the constants after
/// it): every float finite, position, speed, attitude, rates, acceleration, thrust and torque
/// within their bounds. A follower never feeds a state that fails this to its controller.
pub fn agent_state(s: &AgentState) -> Result<(), BoundError> {
    within("time_s", s.time_s, 0.0, MAX_TIME_S)?;
    step("step", s.step)?;
    let x = &s.state;
    let limits = [
        ("state.p_m", MAX_POSITION_M),
        ("state.v_mps", MAX_SPEED_MPS),
        ("state.zeta_rad", MAX_TILT_RAD),
        ("state.eta_rad_s", MAX_ANGULAR_RATE_RAD_S),
    ];
    for (block, (field, max)) in limits.iter().enumerate() {
        for axis in 0..3 {
            let limit = if block == 2 && axis == 2 { MAX_YAW_RAD } else { *max };
            element(field, axis, x[3 * block + axis], limit)?;
        }
    }
    axes("accel_mps2", &s.accel_mps2, MAX_ACCEL_MPS2)?;
    magnitude("yaw_rate_rad_s", s.yaw_rate_rad_s, MAX_ANGULAR_RATE_RAD_S)?;
    magnitude("yaw_accel_rad_s2", s.yaw_accel_rad_s2, MAX_ANGULAR_ACCEL_RAD_S2)?;
    within("thrust_n", s.thrust_n, 0.0, MAX_THRUST_N)?;
    axes("torque_nm", &s.torque_nm, MAX_TORQUE_NM)?;
    if let Some(e) = s.formation_error_m {
        within("formation_error_m", e, 0.0, 2.0 * MAX_POSITION_M)?;
    }
    Ok(())
}

fn step(field: &str, k: u64) -> Result<(), BoundError> {
    if k <= MAX_STEPS {
        Ok(())
    } else {
        Err(fail(field, format!("must be at most {MAX_STEPS}, got {k}")))
    }
}

/// An event: its time finite and bounded, its lists and texts bounded.
pub fn event(e: &Event) -> Result<(), BoundError> {
    within("time_s", e.time_s, 0.0, MAX_TIME_S)?;
    match &e.kind {
        EventKind::Completed { metrics_json } => text("kind.Completed.metrics_json", metrics_json),
        EventKind::FormationChanged { followers, .. } => {
            count("kind.FormationChanged.followers", followers.len(), 0, MAX_FOLLOWERS as usize).map(drop)
        }
        _ => Ok(()),
    }
}

/// A message kind's bound check, and the agent id its payload names (checked against the key's
/// `{id}` by [`crate::DecodeStats::accept`]).
pub trait Bounded {
    fn check_bounds(&self) -> Result<(), BoundError>;
    /// The agent the payload is from or for, when its key names one too.
    fn agent_id(&self) -> Option<AgentId> {
        None
    }
    /// Whether the payload may arrive on `key` at all, beyond [`key_agent`].
    fn check_key(&self, _key: &str) -> Result<(), BoundError> {
        Ok(())
    }
}

impl Bounded for AgentState {
    fn check_bounds(&self) -> Result<(), BoundError> {
        agent_state(self)
    }
    fn agent_id(&self) -> Option<AgentId> {
        Some(self.agent)
    }
}

impl Bounded for TickAck {
    fn check_bounds(&self) -> Result<(), BoundError> {
        step("step", self.step)
    }
    fn agent_id(&self) -> Option<AgentId> {
        Some(self.agent)
    }
}

impl Bounded for Assignment {
    fn check_bounds(&self) -> Result<(), BoundError> {
        assignment(self)
    }
    fn agent_id(&self) -> Option<AgentId> {
        Some(self.agent)
    }
}

impl Bounded for ClockTick {
    fn check_bounds(&self) -> Result<(), BoundError> {
        step("step", self.step)
    }
}

impl Bounded for Event {
    fn check_bounds(&self) -> Result<(), BoundError> {
        event(self)
    }
    fn agent_id(&self) -> Option<AgentId> {
        self.kind.origin()
    }
    fn check_key(&self, key: &str) -> Result<(), BoundError> {
        event_key(self, key)
    }
}

impl Bounded for MissionRequest {
    fn check_bounds(&self) -> Result<(), BoundError> {
        match self {
            MissionRequest::Start(spec) => mission_spec(spec),
            MissionRequest::Reform { formation: Some(f), .. } => formation("formation", f),
            MissionRequest::Reform { formation: None, .. }
            | MissionRequest::Stop { .. }
            | MissionRequest::Status { .. } => Ok(()),
        }
    }
}

impl Bounded for MissionReply {
    fn check_bounds(&self) -> Result<(), BoundError> {
        match self {
            MissionReply::Refused { reason } => text("reason", reason),
            MissionReply::Status(report) => count("agents", report.agents.len(), 0, MAX_AGENTS).map(drop),
            MissionReply::Accepted { .. } | MissionReply::Stopped { .. } | MissionReply::Reformed { .. } => {
                Ok(())
            }
        }
    }
}

/// The payload's agent id equals the `{id}` of the key it came on (keys without an id, or that
/// do not parse, name no agent and pass: the subscription pattern already chose them).
pub fn key_agent(key: &str, payload: Option<AgentId>) -> Result<(), BoundError> {
    let from_key = Key::agent_of(key);
    match (from_key, payload) {
        (Some(k), Some(p)) if k != p => {
            Err(fail("agent", format!("the payload names agent {p}, its key {key:?} agent {k}")))
        }
        _ => Ok(()),
    }
}

/// An agent's own kinds only on its own `agent/{id}/event` key, the coordinator's only on the
/// shared `event` key ([`EventKind::origin`]): one agent's credential cannot speak for another
/// or for the coordinator. (Which agent: [`key_agent`].) Other keys pass: the subscription
/// chose them.
pub fn event_key(e: &Event, key: &str) -> Result<(), BoundError> {
    match (key.parse::<Key>(), e.kind.origin()) {
        (Ok(Key::Event { .. }), Some(agent)) => Err(fail(
            "kind",
            format!("agent {agent}'s own event on the coordinator's key {key:?} (agents publish on agent/{{id}}/event)"),
        )),
        (Ok(Key::AgentEvent { .. }), None) => {
            Err(fail("kind", format!("a coordinator event on the agent key {key:?}")))
        }
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests;
