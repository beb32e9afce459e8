//! The JSON types of the REST API (request bodies with `deny_unknown_fields`, and answers).
//! They are the OpenAPI schemas too (`utoipa::ToSchema`). Units are in the field names.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// An optional count or id: JSON Schema's `integer` includes `30.0`, so an integral number
/// written with a fraction is accepted too (anything else is the usual 400).
fn integer<'de, D: serde::Deserializer<'de>>(de: D) -> Result<Option<u32>, D::Error> {
    let Some(x) = Option::<serde_json::Number>::deserialize(de)? else { return Ok(None) };
    number_to_u32::<D::Error>(&x).map(Some)
}

/// An optional list of ids, each as [`integer`] takes it.
pub(crate) fn integers<'de, D: serde::Deserializer<'de>>(de: D) -> Result<Option<Vec<u32>>, D::Error> {
    let Some(xs) = Option::<Vec<serde_json::Number>>::deserialize(de)? else { return Ok(None) };
    xs.iter().map(number_to_u32::<D::Error>).collect::<Result<Vec<_>, _>>().map(Some)
}

fn number_to_u32<E: serde::de::Error>(x: &serde_json::Number) -> Result<u32, E> {
    if let Some(n) = x.as_u64() {
        return u32::try_from(n).map_err(|_| E::custom(format!("{n} is not a u32")));
    }
    match x.as_f64() {
        Some(f) if f.fract() == 0.0 && (0.0..=f64::from(u32::MAX)).contains(&f) => Ok(f as u32),
        _ => Err(E::custom(format!("{x} is not an integer in [0, {}]", u32::MAX))),
    }
}

/// One number for every axis, or `[x, y, z]` (attitude gains: `[phi, theta, psi]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(untagged)]
pub enum AxesBody {
    All(f64),
    Each([f64; 3]),
}

impl From<AxesBody> for sim::config::Axes {
    fn from(a: AxesBody) -> Self {
        match a {
            AxesBody::All(x) => Self::All(x),
            AxesBody::Each(v) => Self::Each(v),
        }
    }
}

/// A leader reference given as waypoints instead of a named scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct WaypointReference {
    /// At least two points `[x, y, z]` (m, world frame, z up).
    pub waypoints: Vec<[f64; 3]>,
    /// Cruise speed between waypoints (m/s, > 0).
    pub speed_mps: f64,
}

/// H-infinity design weights of Theorem 2 (defaults W1 = 12, W2 = 3, W3 = 4, W4 = 0.01).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct WeightsBody {
    pub w1: Option<AxesBody>,
    pub w2: Option<AxesBody>,
    pub w3: Option<AxesBody>,
    pub w4: Option<AxesBody>,
}

/// Explicit H-infinity gains, checked against Theorem 2 (15)-(18).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct HinfGainsBody {
    pub k_p: AxesBody,
    pub k_v: AxesBody,
    pub k_zeta: AxesBody,
    pub k_eta: AxesBody,
}

/// hinf-i's disturbance observer (MODEL-hinf-i.md): its bandwidth L, checked by (D2).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct HinfIBody {
    /// Bandwidth L (rad/s), > 0 and at most 1000 (default 20); only with `controller = "hinf-i"`.
    pub observer_rad_s: Option<AxesBody>,
}

/// Explicit integral-backstepping gains (each > 0).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct IbsGainsBody {
    pub b: Option<AxesBody>,
    pub c: Option<AxesBody>,
    pub k: Option<AxesBody>,
}

/// One follower's place relative to the leader (`delta` points from follower to leader).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct GeometryBody {
    /// Distance to the leader (m, > 0).
    pub d_m: f64,
    /// Elevation of `delta` (rad); negative puts the follower above the leader.
    pub rho_rad: f64,
    /// Azimuth of `delta` from the leader's heading (rad).
    pub sigma_rad: f64,
}

impl From<GeometryBody> for wire::Geometry {
    fn from(g: GeometryBody) -> Self {
        Self { d_m: g.d_m, rho_rad: g.rho_rad, sigma_rad: g.sigma_rad }
    }
}

/// Either a named shape with a spacing, or one geometry per follower.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FormationBody {
    /// `line`, `v`, `column` or `ring`.
    pub shape: Option<String>,
    /// Spacing of the named shape (m, > 0; default 2).
    pub spacing_m: Option<f64>,
    /// Explicit geometries, one per follower in order.
    pub geometry: Option<Vec<GeometryBody>>,
}

/// How simulated time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum ClockBody {
    Lockstep,
    Realtime,
}

/// `POST /api/missions`. Every field is optional; the defaults fly `path1` with one H-infinity
/// follower in the scenario's own geometry, nominal conditions, in real time.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MissionBody {
    /// Named scenario: `path1`, `path2`, `square`, `helix`, `eight` (default `path1`).
    pub scenario: Option<String>,
    /// A waypoint reference instead of a named scenario.
    pub reference: Option<WaypointReference>,
    /// `hinf`, `ibs` or `hinf-i` (default `hinf`).
    pub controller: Option<String>,
    /// H-infinity attenuation level, > 1 (default 2).
    pub gamma: Option<f64>,
    pub weights: Option<WeightsBody>,
    pub gains: Option<HinfGainsBody>,
    pub ibs: Option<IbsGainsBody>,
    pub hinf_i: Option<HinfIBody>,
    /// Agents beyond the leader (default 1).
    #[serde(default, deserialize_with = "integer")]
    pub followers: Option<u32>,
    /// Default: the scenario's geometry, spread evenly around the leader.
    pub formation: Option<FormationBody>,
    /// Preferred leader; must be a known agent.
    #[serde(default, deserialize_with = "integer")]
    pub leader: Option<u32>,
    /// `nominal`, `disturbed`, `plus30`, `minus30`, `leader-only`, `mass20` (default `nominal`).
    pub circumstance: Option<String>,
    /// Default `realtime`.
    pub clock: Option<ClockBody>,
    /// Default: the scenario's own duration (s).
    pub duration_s: Option<f64>,
    /// Publish the state every N control steps, N >= 1 (default 20: 50 Hz at dt = 1 ms).
    #[serde(default, deserialize_with = "integer")]
    pub publish_every_steps: Option<u32>,
}

/// `POST /api/missions/{id}/formation`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FormationChangeBody {
    pub formation: Option<FormationBody>,
    /// New leader; must be a known agent.
    #[serde(default, deserialize_with = "integer")]
    pub leader: Option<u32>,
}

/// Answer to a created mission (also the `Location` target).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MissionCreated {
    pub id: u64,
    pub epoch: u64,
    pub leader: u32,
    /// `/api/missions/{id}`.
    pub location: String,
}

/// Live metrics computed from the telemetry seen so far.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize, ToSchema)]
pub struct LiveMetrics {
    /// RMS of every follower's formation error (m).
    pub formation_error_rms_m: Option<f64>,
    /// Largest formation error seen (m).
    pub formation_error_max_m: Option<f64>,
    /// Samples received for this mission.
    pub samples: u64,
    /// Latest mission time seen (s).
    pub time_s: f64,
}

/// One agent of a mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MissionAgent {
    pub id: u32,
    /// `leader`, `follower`, `unassigned`.
    pub role: String,
    /// `idle`, `waiting`, `flying`, `hold`, `done`.
    pub mode: String,
    pub formation_error_m: Option<f64>,
    pub leader_distance_m: Option<f64>,
    /// Since this service last received its state (ms).
    pub last_seen_ms: u64,
}

/// The coordinator's own view, when it answered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CoordinatorView {
    pub lifecycle: String,
    pub epoch: u64,
    pub leader: Option<u32>,
    pub agents: Vec<MissionAgent>,
}

/// A mission in a list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MissionSummary {
    pub id: u64,
    /// `created`, `assigning`, `running`, `completed`, `aborted`; none before any event.
    pub lifecycle: Option<String>,
    pub epoch: u64,
    pub leader: Option<u32>,
    pub scenario: Option<String>,
    /// Started through this service (so its request is known).
    pub created_here: bool,
    /// Agents whose latest state belongs to the mission (the detail lists them as `agents`).
    pub agent_count: usize,
    pub live: LiveMetrics,
}

/// `GET /api/missions/{id}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct MissionDetail {
    #[serde(flatten)]
    pub summary: MissionSummary,
    /// The request it was started with, when started here.
    pub request: Option<MissionBody>,
    pub agents: Vec<MissionAgent>,
    /// The final metrics (MODEL.md section 8) once completed.
    #[schema(value_type = Option<Object>)]
    pub final_metrics: Option<serde_json::Value>,
    pub coordinator: Option<CoordinatorView>,
    /// Why `coordinator` is missing.
    pub coordinator_error: Option<String>,
}

/// Answer to a stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Stopped {
    pub mission: u64,
    pub stopped: bool,
}

/// Link health an agent reports about itself.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct HealthView {
    pub decode_errors: u64,
    pub missed_deadlines: u64,
    pub leader_age_ms: Option<u32>,
}

/// One agent of the roster.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RosterAgent {
    pub id: u32,
    /// Its liveliness token is present.
    pub present: bool,
    pub mission: Option<u64>,
    pub role: Option<String>,
    pub mode: Option<String>,
    pub health: Option<HealthView>,
    /// Since the last state was received (ms); none if never.
    pub last_seen_ms: Option<u64>,
}

/// One SVG figure of a report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Figure {
    pub name: String,
    /// The SVG document.
    pub svg: String,
}

/// `GET /api/missions/{id}/report`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Report {
    pub mission: u64,
    pub lifecycle: Option<String>,
    #[schema(value_type = Option<Object>)]
    pub metrics: Option<serde_json::Value>,
    pub live: LiveMetrics,
    pub figures: Vec<Figure>,
}

/// A named scenario and its sampled reference path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ScenarioInfo {
    pub name: String,
    pub duration_s: f64,
    /// The leader reference sampled every second, `[x, y, z]` (m).
    pub reference_m: Vec<[f64; 3]>,
}

/// `GET /api/scenarios`: what the form can offer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Catalog {
    pub scenarios: Vec<ScenarioInfo>,
    pub circumstances: Vec<String>,
    pub controllers: Vec<String>,
    pub shapes: Vec<String>,
}
