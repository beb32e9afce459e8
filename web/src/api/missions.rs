//! `/api/missions...`: start, list, inspect, stop, re-form, report.

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{Path, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use wire::{MissionReply, MissionRequest};

use super::body::{
    CoordinatorView, FormationChangeBody, MissionAgent, MissionBody, MissionCreated, MissionDetail,
    MissionSummary, Report, Stopped,
};
use super::{AppState, Authorized};
use crate::bus::LinkError;
use crate::error::{AppError, Problem};
use crate::registry::MissionRecord;
use crate::telemetry::frame::{lifecycle_name, mode_name, role_name};
use crate::telemetry::MissionSnapshot;
use crate::{report as figures, validate};

const IDEMPOTENCY_KEY: &str = "idempotency-key";

fn link_error(e: LinkError) -> AppError {
    AppError::Unavailable(e.to_string())
}

/// A mission id from the path; a 400 naming `id` instead of axum's plain-text rejection.
pub fn mission_id(raw: &str) -> Result<u64, AppError> {
    raw.parse().map_err(|_| AppError::Malformed {
        field: "id".into(),
        reason: format!("{raw:?} is not a mission number"),
    })
}

/// The body, or a problem document: 413 beyond [`super::MAX_BODY_BYTES`], else 400.
pub(crate) fn body_bytes(body: Result<Bytes, BytesRejection>) -> Result<Bytes, AppError> {
    body.map_err(|r| match r.status() {
        StatusCode::PAYLOAD_TOO_LARGE => AppError::TooLarge(super::MAX_BODY_BYTES),
        _ => AppError::Malformed { field: "body".into(), reason: r.body_text() },
    })
}

fn created(c: &MissionCreated) -> Response {
    let mut response = (StatusCode::CREATED, Json(c.clone())).into_response();
    if let Ok(location) = c.location.parse() {
        response.headers_mut().insert(header::LOCATION, location);
    }
    response
}

fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>, AppError> {
    let Some(raw) = headers.get(IDEMPOTENCY_KEY) else { return Ok(None) };
    let bad = |reason: &str| AppError::Malformed { field: "Idempotency-Key".into(), reason: reason.into() };
    let key = raw.to_str().map_err(|_| bad("must be visible ASCII"))?;
    if key.is_empty() || key.len() > 255 {
        return Err(bad("must be 1 to 255 characters"));
    }
    // The documented pattern `^[!-~]([ -~]*[!-~])?$`: printable ASCII, no tab, not starting or
    // ending with a space.
    let printable = |b: &u8| (b' '..=b'~').contains(b);
    let visible = |b: Option<&u8>| b.is_some_and(|b| (b'!'..=b'~').contains(b));
    if !key.as_bytes().iter().all(printable)
        || !visible(key.as_bytes().first())
        || !visible(key.as_bytes().last())
    {
        return Err(bad("must be printable ASCII, starting and ending with a visible character"));
    }
    Ok(Some(key.to_string()))
}

/// Start a mission.
#[utoipa::path(post, path = "/api/missions", tag = "missions", request_body = MissionBody,
    params(("Idempotency-Key" = Option<String>, Header,
        description = "A retried request with the same key and body gets the first answer; never two missions")),
    responses(
        (status = 201, description = "Started", body = MissionCreated, headers(("Location" = String, description = "/api/missions/{id}"))),
        (status = 400, description = "Malformed body or unknown field", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Refused for the swarm's state: not enough live agents, a mission already running, an \
            unknown leader", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A value out of its documented range, or a schema-valid body that breaks a rule tying \
            fields together: explicit gains violating Theorem 2, followers closer than the minimum \
            separation, not one geometry per follower, both scenario and reference, a waypoint path \
            longer than the maximum duration", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "The coordinator did not answer", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn create(
    _auth: Authorized,
    State(app): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, AppError> {
    let request: MissionBody = validate::parse(&body_bytes(body)?)?;
    let key = idempotency_key(&headers)?;
    let _one_at_a_time = app.create_lock.lock().await;
    if let Some(key) = &key {
        if let Some(first) = app.registry.by_key(key) {
            if first.body == request {
                return Ok(created(&first.created));
            }
            // A conflict with what the key did before, not a bad value (schema-valid either way).
            return Err(AppError::Conflict(
                "Idempotency-Key: was already used for a different request body".into(),
            ));
        }
    }
    let roster = app.telemetry.known_agents().await?;
    let spec = validate::mission(&request, &roster)?;
    let (scenario, followers) = (spec.scenario.clone(), spec.followers);
    match app.link.request(MissionRequest::Start(spec)).await.map_err(link_error)? {
        MissionReply::Accepted { mission, epoch, leader } => {
            let c = MissionCreated {
                id: mission,
                epoch,
                leader: leader.0,
                location: format!("/api/missions/{mission}"),
            };
            app.registry
                .insert(MissionRecord { created: c.clone(), body: request, scenario, followers }, key);
            Ok(created(&c))
        }
        MissionReply::Refused { reason } => Err(AppError::Refused(reason)),
        other => Err(AppError::Unavailable(format!("unexpected reply to Start: {other:?}"))),
    }
}

fn summary(id: u64, record: Option<&MissionRecord>, snap: Option<&MissionSnapshot>) -> MissionSummary {
    MissionSummary {
        id,
        lifecycle: snap.and_then(|s| s.lifecycle).map(str::to_string),
        epoch: snap.map_or_else(|| record.map_or(0, |r| r.created.epoch), |s| s.epoch),
        leader: snap.and_then(|s| s.leader).map(|a| a.0).or(record.map(|r| r.created.leader)),
        scenario: record.map(|r| r.scenario.clone()),
        created_here: record.is_some(),
        agent_count: snap.map_or(0, |s| s.agents.len()),
        live: snap.map(|s| s.live).unwrap_or_default(),
    }
}

/// List the missions started here or seen on the telemetry. Mission 0 is not one: idle agents
/// publish their heartbeat states with mission 0 (WIRE.md), so it is left out.
#[utoipa::path(get, path = "/api/missions", tag = "missions", responses(
        (status = 200, body = Vec<MissionSummary>),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn list(
    _auth: Authorized,
    State(app): State<AppState>,
) -> Result<Json<Vec<MissionSummary>>, AppError> {
    let snaps = app.telemetry.missions().await?;
    let records = app.registry.all();
    let mut ids: Vec<u64> = records
        .iter()
        .map(|r| r.created.id)
        .chain(snaps.iter().map(|s| s.id))
        .filter(|id| *id != 0)
        .collect();
    ids.sort_unstable();
    ids.dedup();
    Ok(Json(
        ids.into_iter()
            .map(|id| {
                summary(id, records.iter().find(|r| r.created.id == id), snaps.iter().find(|s| s.id == id))
            })
            .collect(),
    ))
}

/// What is known of a mission; 404 if neither this service, the telemetry nor the
/// coordinator knows it.
struct Known {
    record: Option<MissionRecord>,
    snap: Option<MissionSnapshot>,
    status: Result<Option<wire::StatusReport>, LinkError>,
}

async fn known(app: &AppState, id: u64, ask_coordinator: bool) -> Result<Known, AppError> {
    let record = app.registry.get(id);
    let snap = app.telemetry.mission(id).await?;
    let status = if ask_coordinator || (record.is_none() && snap.is_none()) {
        match app.link.request(MissionRequest::Status { mission: Some(id) }).await {
            Ok(MissionReply::Status(r)) if r.mission == id => Ok(Some(r)),
            Ok(_) => Ok(None),
            Err(e) => Err(e),
        }
    } else {
        Ok(None)
    };
    if record.is_none() && snap.is_none() && !matches!(status, Ok(Some(_))) {
        return Err(AppError::MissionNotFound(id));
    }
    Ok(Known { record, snap, status })
}

/// One mission: lifecycle, epoch, leader, per-agent mode, live and final metrics.
#[utoipa::path(get, path = "/api/missions/{id}", tag = "missions",
    params(("id" = u64, Path, description = "Mission number")),
    responses(
        (status = 200, body = MissionDetail),
        (status = 400, description = "Not a mission number", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn get_one(
    _auth: Authorized,
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<MissionDetail>, AppError> {
    let id = mission_id(&id)?;
    let k = known(&app, id, true).await?;
    let (coordinator, coordinator_error) = match k.status {
        Ok(Some(r)) => (
            Some(CoordinatorView {
                lifecycle: lifecycle_name(r.lifecycle).into(),
                epoch: r.epoch,
                leader: r.leader.map(|a| a.0),
                agents: r
                    .agents
                    .iter()
                    .map(|a| MissionAgent {
                        id: a.agent.0,
                        role: role_name(a.role).into(),
                        mode: mode_name(a.mode).into(),
                        formation_error_m: None,
                        leader_distance_m: None,
                        last_seen_ms: a.last_seen_ms,
                    })
                    .collect(),
            }),
            None,
        ),
        Ok(None) => (None, Some("the coordinator does not know this mission".into())),
        Err(e) => (None, Some(e.to_string())),
    };
    let mut s = summary(id, k.record.as_ref(), k.snap.as_ref());
    if s.lifecycle.is_none() {
        s.lifecycle = coordinator.as_ref().map(|c| c.lifecycle.clone());
    }
    Ok(Json(MissionDetail {
        summary: s,
        request: k.record.map(|r| r.body),
        agents: k.snap.as_ref().map(|s| s.agents.clone()).unwrap_or_default(),
        final_metrics: k.snap.and_then(|s| s.final_metrics),
        coordinator,
        coordinator_error,
    }))
}

/// Stop (abort) a mission.
#[utoipa::path(post, path = "/api/missions/{id}/stop", tag = "missions",
    params(("id" = u64, Path, description = "Mission number")),
    responses(
        (status = 200, body = Stopped),
        (status = 400, description = "Not a mission number", body = Problem, content_type = "application/problem+json"),
        (status = 401, body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "The coordinator refused (e.g. already over)",
            body = Problem, content_type = "application/problem+json"),
        (status = 503, body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn stop(
    _auth: Authorized,
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Stopped>, AppError> {
    let id = mission_id(&id)?;
    known(&app, id, false).await?;
    match app.link.request(MissionRequest::Stop { mission: id }).await.map_err(link_error)? {
        MissionReply::Stopped { mission } => Ok(Json(Stopped { mission, stopped: true })),
        MissionReply::Refused { reason } => Err(AppError::Conflict(reason)),
        other => Err(AppError::Unavailable(format!("unexpected reply to Stop: {other:?}"))),
    }
}

/// The number of followers a mission flies now: the coordinator's view (which knows about lost
/// agents) when it answered, else what it was started with, else what the telemetry shows.
fn current_followers(k: &Known) -> u32 {
    let count = |n: usize| u32::try_from(n).unwrap_or(u32::MAX);
    match (&k.status, &k.record, &k.snap) {
        (Ok(Some(r)), _, _) => count(r.agents.iter().filter(|a| a.role == wire::Role::Follower).count()),
        (_, Some(r), _) => r.followers,
        (_, None, Some(s)) => count(s.agents.len().saturating_sub(1)),
        (_, None, None) => 0,
    }
}

/// Change the geometry and/or the leader mid-flight: validated here, then sent to the
/// coordinator as a `Reform` (a new epoch for every member). A new leader that was a follower
/// swaps places with the old leader.
#[utoipa::path(post, path = "/api/missions/{id}/formation", tag = "missions",
    params(("id" = u64, Path, description = "Mission number")),
    request_body = FormationChangeBody,
    responses(
        (status = 200, description = "Applied: the mission with its new epoch and leader", body = MissionSummary),
        (status = 400, body = Problem, content_type = "application/problem+json"),
        (status = 401, body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Refused for the mission's or the swarm's state: the leader is unknown or not a live \
            member, the mission is over",
            body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "A value out of its documented range, or a schema-valid body that breaks a rule tying \
            fields together: followers closer than the minimum separation, not one geometry per \
            follower, neither formation nor leader",
            body = Problem, content_type = "application/problem+json"),
        (status = 503, body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn change_formation(
    _auth: Authorized,
    State(app): State<AppState>,
    Path(id): Path<String>,
    body: Result<Bytes, BytesRejection>,
) -> Result<Json<MissionSummary>, AppError> {
    let id = mission_id(&id)?;
    let request: FormationChangeBody = validate::parse(&body_bytes(body)?)?;
    let k = known(&app, id, true).await?;
    let scenario = match &k.record {
        Some(r) => validate::scenario_of(&r.body)?,
        None => validate::scenario_of(&MissionBody::default())?,
    };
    let roster = app.telemetry.known_agents().await?;
    let (formation, leader) =
        validate::formation_change(&request, &scenario, current_followers(&k), &roster)?;
    match app
        .link
        .request(MissionRequest::Reform { mission: id, formation, leader })
        .await
        .map_err(link_error)?
    {
        MissionReply::Reformed { mission, epoch, leader } => {
            let mut s = summary(mission, k.record.as_ref(), k.snap.as_ref());
            (s.epoch, s.leader) = (epoch, Some(leader.0));
            Ok(Json(s))
        }
        MissionReply::Refused { reason } => Err(AppError::Refused(reason)),
        other => Err(AppError::Unavailable(format!("unexpected reply to Reform: {other:?}"))),
    }
}

/// Metrics and SVG figures of a finished mission.
#[utoipa::path(get, path = "/api/missions/{id}/report", tag = "missions",
    params(("id" = u64, Path, description = "Mission number")),
    responses(
        (status = 200, body = Report),
        (status = 400, description = "Not a mission number", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 409, description = "Still running", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn report(
    _auth: Authorized,
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Report>, AppError> {
    let id = mission_id(&id)?;
    let record = app.registry.get(id);
    let Some(history) = app.telemetry.history(id).await? else {
        return Err(if record.is_some() {
            AppError::Conflict(format!("mission {id} has no telemetry yet"))
        } else {
            AppError::MissionNotFound(id)
        });
    };
    if !history.snapshot.finished {
        return Err(AppError::Conflict(format!(
            "mission {id} is still running; its report is ready once it has completed or been aborted"
        )));
    }
    // The record's body gives the reference (named or waypoints) of a mission started here.
    let scenario = record.as_ref().and_then(|r| validate::scenario_of(&r.body).ok());
    Ok(Json(figures::build(&history, scenario.as_ref())))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(value: &[u8]) -> Result<Option<String>, AppError> {
        let mut headers = HeaderMap::new();
        headers.insert(IDEMPOTENCY_KEY, axum::http::HeaderValue::from_bytes(value).expect("header value"));
        idempotency_key(&headers)
    }

    #[test]
    fn idempotency_keys_follow_the_documented_pattern() {
        assert_eq!(key(b"retry 1").expect("printable").as_deref(), Some("retry 1"));
        for bad in [&b"a\tb"[..], b"a ", b" a"] {
            assert!(key(bad).is_err(), "{bad:?}");
        }
    }
}
