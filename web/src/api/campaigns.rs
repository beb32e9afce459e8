//! `/api/campaigns...`: start a robustness campaign (the body is the campaign file's content as
//! JSON, `sim::campaign::CampaignConfig`), list them, read one's status and summary, its
//! `samples.csv`, `samples.arrow`, CAMPAIGN.md and figures. Progress streams over the WebSocket of
//! [`crate::ws::campaign_progress`].
//!
//! Validation is `sim`'s own ([`CampaignConfig::validate`], what `swarm campaign` runs); this
//! module adds only what a web request needs on top: at most
//! [`crate::campaigns::MAX_SAMPLES`] samples, [`crate::campaigns::MAX_AGENT_STEPS`] of work,
//! and a body no longer than the campaign text `sim` accepts
//! ([`sim::campaign::config::MAX_TEXT_BYTES`]).

use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use sim::campaign::config::MAX_TEXT_BYTES;
use sim::campaign::{Campaign, CampaignConfig, CampaignError};
use sim::config::ConfigError;
use sim::scenario::ScenarioError;

use super::campaign_body::{CampaignCreated, CampaignDetail, CampaignProgress, CampaignState};
use super::{AppState, Authorized};
use crate::campaigns::{CampaignResults, StartError, MAX_AGENT_STEPS, MAX_SAMPLES};
use crate::error::{AppError, Problem};
use crate::validate;

/// Samples when the body gives none (`sim`'s default).
pub const DEFAULT_SAMPLES: u64 = 1000;

/// A campaign id from the path; a 400 naming `id` instead of axum's plain-text rejection.
pub fn campaign_id(raw: &str) -> Result<u64, AppError> {
    raw.parse().map_err(|_| AppError::Malformed {
        field: "id".into(),
        reason: format!("{raw:?} is not a campaign number"),
    })
}

/// `sim`'s refusal as a problem naming the field of the body.
fn campaign_error(e: CampaignError) -> AppError {
    match e {
        CampaignError::Parse(reason) => AppError::Malformed { field: "body".into(), reason },
        CampaignError::Invalid { field, reason } => AppError::Invalid { field, reason },
        CampaignError::Mission(e) => mission_error(e),
        e @ CampaignError::Sample { .. } => AppError::invalid("params", e),
    }
}

/// The base mission's refusal, its field under `mission.`.
fn mission_error(e: ConfigError) -> AppError {
    match e {
        ConfigError::Invalid { field: "observer_rad_s", reason } => {
            AppError::invalid("mission.hinf_i.observer_rad_s", reason)
        }
        ConfigError::Invalid { field, reason } => AppError::invalid(format!("mission.{field}"), reason),
        ConfigError::Parse(reason) => AppError::Malformed { field: "mission".into(), reason },
        e @ ConfigError::Scenario(ScenarioError::UnknownScenario(_)) => {
            AppError::invalid("mission.scenario", e)
        }
        e @ ConfigError::Scenario(ScenarioError::UnknownCircumstance(_)) => {
            AppError::invalid("mission.circumstance", e)
        }
        e @ (ConfigError::Gains(_) | ConfigError::HinfIGains(_)) => AppError::invalid("mission.hinf", e),
        e @ ConfigError::IbsGains(_) => AppError::invalid("mission.ibs", e),
    }
}

/// Parses and validates the body: `sim`'s rules, then the web's bounds on the work.
pub fn campaign(bytes: &[u8]) -> Result<Campaign, AppError> {
    if bytes.len() > MAX_TEXT_BYTES {
        return Err(AppError::TooLarge(MAX_TEXT_BYTES));
    }
    let config: CampaignConfig = validate::parse_integral(bytes)?;
    let samples = config.samples.unwrap_or(DEFAULT_SAMPLES);
    if !(1..=MAX_SAMPLES).contains(&samples) {
        return Err(AppError::invalid(
            "samples",
            format!(
                "must be between 1 and {MAX_SAMPLES} in a web request (swarm campaign flies more), got {samples}"
            ),
        ));
    }
    let campaign = CampaignConfig { samples: Some(samples), ..config }.validate().map_err(campaign_error)?;
    // Duration, step and vehicles are not sampled: sample 0 tells every sample's work.
    let runs = campaign.sample(0).map_err(campaign_error)?;
    let per_sample: u128 = runs.iter().map(|r| u128::from(r.steps()) * (r.followers() as u128 + 1)).sum();
    let work = per_sample * u128::from(campaign.samples);
    if work > u128::from(MAX_AGENT_STEPS) {
        return Err(AppError::invalid(
            "samples",
            format!(
                "{} samples of {per_sample} agent-steps each (controllers x vehicles x duration_s / dt_s) are \
                {work}, more than the {MAX_AGENT_STEPS} a web campaign may fly",
                campaign.samples
            ),
        ));
    }
    Ok(campaign)
}

/// Start a campaign.
#[utoipa::path(post, path = "/api/campaigns", tag = "campaigns", request_body = CampaignBody,
    responses(
        (status = 202, description = "Started: follow its progress WebSocket, then read its summary", body = CampaignCreated,
            headers(("Location" = String, description = "/api/campaigns/{id}"))),
        (status = 400, description = "Malformed body or unknown field", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "A campaign is already running (one at a time)", body = Problem,
            content_type = "application/problem+json"),
        (status = 413, description = "The body is longer than 65536 bytes", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A value out of its documented range, or a rule tying fields together: a uniform's lo \
            above its hi or a normal's mean outside [min, max], a pulse onset beyond the mission's duration, gusts.period_s \
            below dt_s, a duration shorter than one step, gains that fail at a distribution's bound, more than 1e10 \
            agent-steps of work (samples x controllers x vehicles x duration_s / dt_s)",
            body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn create(
    _auth: Authorized,
    State(app): State<AppState>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, AppError> {
    let bytes = super::missions::body_bytes(body)?;
    // Validation resolves a few gain designs (milliseconds), like a mission's.
    let campaign = campaign(&bytes)?;
    let (samples, controllers) =
        (campaign.samples, campaign.controllers.iter().map(ToString::to_string).collect());
    let id = app.campaigns.start(campaign).map_err(|e| match e {
        StartError::Busy(_) => AppError::Conflict(e.to_string()),
        StartError::Thread(_) => AppError::Internal(e.to_string()),
    })?;
    let location = format!("/api/campaigns/{id}");
    let created = CampaignCreated {
        id,
        progress: format!("{location}/progress"),
        location: location.clone(),
        samples,
        controllers,
    };
    let mut response = (StatusCode::ACCEPTED, Json(created)).into_response();
    if let Ok(location) = location.parse() {
        response.headers_mut().insert(header::LOCATION, location);
    }
    Ok(response)
}

/// The kept campaigns (the newest 8), oldest first.
#[utoipa::path(get, path = "/api/campaigns", tag = "campaigns", responses(
        (status = 200, body = Vec<CampaignProgress>),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn list(_auth: Authorized, State(app): State<AppState>) -> Json<Vec<CampaignProgress>> {
    Json(app.campaigns.list())
}

fn not_found(id: u64) -> AppError {
    AppError::NotFound(format!("campaign {id} not found (only the newest 8 are kept)"))
}

/// A campaign's progress and, once done, its summary.
#[utoipa::path(get, path = "/api/campaigns/{id}", tag = "campaigns",
    params(("id" = u64, Path, description = "Campaign number")),
    responses(
        (status = 200, body = CampaignDetail),
        (status = 400, description = "Not a campaign number", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn get_one(
    _auth: Authorized,
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<CampaignDetail>, AppError> {
    let id = campaign_id(&id)?;
    let (progress, results) = app.campaigns.get(id).ok_or_else(|| not_found(id))?;
    Ok(Json(CampaignDetail { progress, summary: results.map(|r| r.summary.clone()) }))
}

/// The results of a finished campaign; 409 while it runs or when it failed.
fn finished(app: &AppState, id: u64) -> Result<Arc<CampaignResults>, AppError> {
    let (progress, results) = app.campaigns.get(id).ok_or_else(|| not_found(id))?;
    match (progress.state, results) {
        (CampaignState::Done, Some(r)) => Ok(r),
        (CampaignState::Failed, _) => {
            Err(AppError::Conflict(format!("campaign {id} failed: {}", progress.error.unwrap_or_default())))
        }
        _ => Err(AppError::Conflict(format!(
            "campaign {id} is running ({} of {} samples)",
            progress.done, progress.total
        ))),
    }
}

fn text(content_type: &'static str, body: String) -> Response {
    ([(header::CONTENT_TYPE, content_type)], body).into_response()
}

/// One file of a finished campaign (`id` from the path), picked from its results.
fn file<B: Into<axum::body::Body>>(
    app: &AppState,
    id: &str,
    content_type: &'static str,
    pick: fn(&CampaignResults) -> B,
) -> Result<Response, AppError> {
    let results = finished(app, campaign_id(id)?)?;
    let body: axum::body::Body = pick(&results).into();
    Ok(([(header::CONTENT_TYPE, content_type)], body).into_response())
}

/// Every sample's drawn values and every controller's metrics, as `swarm campaign` writes them.
#[utoipa::path(get, path = "/api/campaigns/{id}/samples.csv", tag = "campaigns",
    params(("id" = u64, Path, description = "Campaign number")),
    responses(
        (status = 200, description = "samples.csv: `sample`, the sampled parameters, then per controller \
            `{controller}.rmse_after_m`, `.peak_after_m`, `.recovery_s`, `.min_separation_m`, `.finite`, `.success`",
            body = String, content_type = "text/csv"),
        (status = 400, description = "Not a campaign number", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The campaign is running or failed", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn samples_csv(
    _auth: Authorized,
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, AppError> {
    file(&app, &id, "text/csv; charset=utf-8", |r| r.csv.clone())
}

/// The same table as `samples.csv`, as an Arrow IPC file (pyarrow `ipc.open_file`, polars
/// `read_ipc`, pandas `read_feather`): one record batch per 256 samples, `sample` UInt64,
/// the drawn values and float metrics Float64, `.finite` and `.success` Bool, no nulls.
#[utoipa::path(get, path = "/api/campaigns/{id}/samples.arrow", tag = "campaigns",
    params(("id" = u64, Path, description = "Campaign number")),
    responses(
        (status = 200, description = "samples.arrow: the columns of samples.csv, typed",
            body = Vec<u8>, content_type = "application/vnd.apache.arrow.file"),
        (status = 400, description = "Not a campaign number", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The campaign is running or failed", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn samples_arrow(
    _auth: Authorized,
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, AppError> {
    file(&app, &id, "application/vnd.apache.arrow.file", |r| r.arrow.clone())
}

/// CAMPAIGN.md: what the numbers say, as `swarm campaign` writes it.
#[utoipa::path(get, path = "/api/campaigns/{id}/CAMPAIGN.md", tag = "campaigns",
    params(("id" = u64, Path, description = "Campaign number")),
    responses(
        (status = 200, body = String, content_type = "text/markdown"),
        (status = 400, description = "Not a campaign number", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The campaign is running or failed", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn markdown(
    _auth: Authorized,
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, AppError> {
    file(&app, &id, "text/markdown; charset=utf-8", |r| r.markdown.clone())
}

/// One figure of a finished campaign: `cdf.svg` (the formation error's CDF per controller),
/// `sensitivity.svg`, or `vs_{param}.svg` (the error against a sampled parameter).
#[utoipa::path(get, path = "/api/campaigns/{id}/figures/{name}", tag = "campaigns",
    params(("id" = u64, Path, description = "Campaign number"),
        ("name" = String, Path, description = "A name the summary's `figures` lists")),
    responses(
        (status = 200, body = String, content_type = "image/svg+xml"),
        (status = 400, description = "Not a campaign number", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No such campaign or figure", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The campaign is running or failed", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn figure(
    _auth: Authorized,
    State(app): State<AppState>,
    Path((id, name)): Path<(String, String)>,
) -> Result<Response, AppError> {
    let r = finished(&app, campaign_id(&id)?)?;
    let svg = r.figures.iter().find(|(n, _)| *n == name).map(|(_, svg)| svg.clone());
    let svg = svg.ok_or_else(|| AppError::NotFound(format!("campaign has no figure {name:?}")))?;
    Ok(text("image/svg+xml", svg))
}

/// The request body in the OpenAPI document: `sim::campaign::CampaignConfig` as JSON. Its
/// schema is written by [`super::campaign_schema`]; this type only names it.
#[derive(utoipa::ToSchema)]
#[allow(dead_code)]
pub struct CampaignBody {
    pub samples: Option<u64>,
}
