//! `GET /api/agents` (the roster) and `GET /api/scenarios` (what the form can offer).

use axum::extract::State;
use axum::Json;
use sim::scenario::{Scenario, CIRCUMSTANCES, SCENARIOS};

use super::body::{Catalog, RosterAgent, ScenarioInfo};
use super::{AppState, Authorized};
use crate::error::{AppError, Problem};

/// Every agent seen by presence or state, with health and last-seen age.
#[utoipa::path(get, path = "/api/agents", tag = "agents", responses(
        (status = 200, body = Vec<RosterAgent>),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn agents(
    _auth: Authorized,
    State(app): State<AppState>,
) -> Result<Json<Vec<RosterAgent>>, AppError> {
    Ok(Json(app.telemetry.roster().await?))
}

/// Scenarios (with their reference paths), circumstances, controllers and shapes.
#[utoipa::path(get, path = "/api/scenarios", tag = "missions", responses(
        (status = 200, body = Catalog),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn scenarios(_auth: Authorized) -> Json<Catalog> {
    let scenarios = SCENARIOS
        .iter()
        .filter_map(|name| Scenario::named(name).ok())
        .map(|s| ScenarioInfo {
            name: s.name.to_string(),
            duration_s: s.duration_s,
            reference_m: reference_path(&s, s.duration_s, 1.0),
        })
        .collect();
    Json(Catalog {
        scenarios,
        circumstances: CIRCUMSTANCES.iter().map(ToString::to_string).collect(),
        controllers: vec!["hinf".into(), "ibs".into(), "hinf-i".into()],
        shapes: crate::validate::SHAPES.iter().map(ToString::to_string).collect(),
    })
}

/// The leader reference of `s` sampled every `step_s` over `[0, until_s]`.
#[must_use]
pub fn reference_path(s: &Scenario, until_s: f64, step_s: f64) -> Vec<[f64; 3]> {
    let n = (until_s / step_s).floor().max(0.0) as usize;
    (0..=n)
        .map(|i| {
            let p = s.reference.sample(i as f64 * step_s).p;
            [p[0], p[1], p[2]]
        })
        .collect()
}
