//! `GET /api/agents` (the roster) and `GET /api/scenarios` (what the form can offer).

use axum::extract::State;
use axum::Json;
use sim::scenario::{Scenario, CIRCUMSTANCES, SCENARIOS};

use super::body::{Catalog, RosterAgent, ScenarioInfo};
use super::AppState;
use crate::error::AppError;

/// Every agent seen by presence or state, with health and last-seen age.
#[utoipa::path(get, path = "/api/agents", tag = "agents", responses((status = 200, body = Vec<RosterAgent>)))]
pub async fn agents(State(app): State<AppState>) -> Result<Json<Vec<RosterAgent>>, AppError> {
    Ok(Json(app.telemetry.roster().await?))
}

/// Scenarios (with their reference paths), circumstances, controllers and shapes.
#[utoipa::path(get, path = "/api/scenarios", tag = "missions", responses((status = 200, body = Catalog)))]
pub async fn scenarios() -> Json<Catalog> {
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
        shapes: vec!["line".into(), "v".into(), "column".into(), "ring".into()],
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
