//! WebSocket telemetry: `GET /api/telemetry` (every mission) and
//! `GET /api/missions/{id}/telemetry`, JSON [`Outgoing`] frames, at most `?hz=` per second.
//! When the service has a token, the upgrade needs it ([`crate::auth`]: a header, or the
//! `bearer.TOKEN` subprotocol browsers can send); without it the answer is a 401 problem.
//!
//! Each client has its own task reading the shared `broadcast` of batches. Frames skipped to
//! honour the client's rate are merged (their events are carried by the next frame sent);
//! frames lost because the client is too slow to take them are counted in `dropped`. A slow
//! client only ever delays itself.
//!
//! `GET /api/campaigns/{id}/progress` streams a campaign's [`CampaignProgress`] instead: the
//! latest value of its `watch` channel whenever it changes (intermediate values a slow client
//! missed are skipped, never queued), then the final `done` or `failed` message and a close.

use std::sync::Arc;
use std::time::Duration;

use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, RawQuery, State};
use axum::http::HeaderMap;
use axum::response::Response;
use tokio::sync::broadcast::{self, error::RecvError};
use tokio::sync::watch;
use tokio::time::Instant;

use crate::api::campaign_body::{CampaignProgress, CampaignState};
use crate::api::campaigns::campaign_id;
use crate::api::missions::mission_id;
use crate::api::AppState;
use crate::auth::{TelemetryAuthorized, TELEMETRY_PROTOCOL};
use crate::error::AppError;
use crate::telemetry::{Batch, EventFrame, Outgoing};

/// Rate range a client may ask for (Hz); the telemetry task's own rate caps it anyway. The
/// lower end keeps the interval between frames (and the events merged into one) bounded.
pub const MIN_HZ: f64 = 0.1;
pub const MAX_HZ: f64 = 1000.0;
/// Events one client's next frame carries at most; older ones are dropped and counted in
/// `dropped`.
pub const MAX_PENDING_EVENTS: usize = 1000;

/// The `hz` query parameter; `None` means every frame.
pub fn rate(query: Option<&str>) -> Result<Option<Duration>, AppError> {
    let Some(query) = query else { return Ok(None) };
    let mut rate = None;
    for pair in query.split('&').filter(|p| !p.is_empty()) {
        let (name, value) = pair.split_once('=').unwrap_or((pair, ""));
        if name != "hz" {
            return Err(AppError::Malformed {
                field: name.to_string(),
                reason: "unknown query parameter (only hz is accepted)".into(),
            });
        }
        let hz: f64 = value.parse().map_err(|_| AppError::Malformed {
            field: "hz".into(),
            reason: format!("{value:?} is not a number"),
        })?;
        if !(hz.is_finite() && (MIN_HZ..=MAX_HZ).contains(&hz)) {
            return Err(AppError::invalid(
                "hz",
                format!("must be a rate in [{MIN_HZ}, {MAX_HZ}] Hz, got {hz}"),
            ));
        }
        rate = Duration::try_from_secs_f64(1.0 / hz).ok();
    }
    Ok(rate)
}

/// A request that is not a WebSocket upgrade gets a problem document (400) like any other bad
/// request, not axum's plain-text rejection.
/// The key must be what RFC 6455 says (base64 of 16 bytes), as the OpenAPI document states;
/// axum only checks that it is there.
fn upgrade(
    headers: &HeaderMap,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<WebSocketUpgrade, AppError> {
    let ws = ws.map_err(|r| AppError::Malformed { field: "Upgrade".into(), reason: r.body_text() })?;
    let key = headers.get("sec-websocket-key").map(|v| v.as_bytes()).unwrap_or_default();
    let base64 = |b: &u8| b.is_ascii_alphanumeric() || *b == b'+' || *b == b'/';
    if !(key.len() == 24 && key[..22].iter().all(base64) && &key[22..] == b"==") {
        return Err(AppError::Malformed {
            field: "Sec-WebSocket-Key".into(),
            reason: "must be 16 bytes in base64 (RFC 6455)".into(),
        });
    }
    Ok(ws)
}

/// Telemetry of every mission.
#[utoipa::path(get, path = "/api/telemetry", tag = "telemetry",
    params(("hz" = Option<f64>, Query, description = "Frames per second at most")),
    responses(
        (status = 101, description = "WebSocket of JSON frames: seq, mission, built_unix_ms, oldest_sample_unix_ms, dropped, \
        agents[], events[]"),
        (status = 400, description = "Not a WebSocket upgrade, or hz not a number",
            body = crate::error::Problem, content_type = "application/problem+json"),
        (status = 422, description = "hz out of range", body = crate::error::Problem, content_type = "application/problem+json"),
    ))]
pub async fn all_missions(
    _auth: TelemetryAuthorized,
    State(app): State<AppState>,
    RawQuery(query): RawQuery,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, AppError> {
    let min_interval = rate(query.as_deref())?;
    let ws = upgrade(&headers, ws)?;
    let rx = app.telemetry.subscribe();
    Ok(ws.protocols([TELEMETRY_PROTOCOL]).on_upgrade(move |socket| client(socket, rx, None, min_interval)))
}

/// Telemetry of one mission.
#[utoipa::path(get, path = "/api/missions/{id}/telemetry", tag = "telemetry",
    params(("id" = u64, Path, description = "Mission number"), ("hz" = Option<f64>, Query, description = "Frames per second at most")),
    responses(
        (status = 101, description = "WebSocket of JSON frames of this mission"),
        (status = 400, description = "Not a WebSocket upgrade, not a mission number, or hz not a number",
            body = crate::error::Problem, content_type = "application/problem+json"),
        (status = 404, body = crate::error::Problem, content_type = "application/problem+json"),
        (status = 422, description = "hz out of range", body = crate::error::Problem, content_type = "application/problem+json"),
    ))]
pub async fn one_mission(
    _auth: TelemetryAuthorized,
    State(app): State<AppState>,
    Path(id): Path<String>,
    RawQuery(query): RawQuery,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, AppError> {
    let id = mission_id(&id)?;
    let min_interval = rate(query.as_deref())?;
    let ws = upgrade(&headers, ws)?;
    if app.registry.get(id).is_none() && app.telemetry.mission(id).await?.is_none() {
        return Err(AppError::MissionNotFound(id));
    }
    let rx = app.telemetry.subscribe();
    Ok(ws
        .protocols([TELEMETRY_PROTOCOL])
        .on_upgrade(move |socket| client(socket, rx, Some(id), min_interval)))
}

/// Sends `value` as a JSON text message; false when the client is gone (or, a bug, the value
/// does not serialise: logged).
async fn send_json(socket: &mut WebSocket, value: &impl serde::Serialize) -> bool {
    match serde_json::to_string(value) {
        Ok(text) => socket.send(Message::Text(text.into())).await.is_ok(),
        Err(e) => {
            tracing::error!(error = %e, "a WebSocket message did not serialise");
            false
        }
    }
}

/// One client's loop; ends when the client goes away or the telemetry stops.
async fn client(
    mut socket: WebSocket,
    mut rx: broadcast::Receiver<Arc<Batch>>,
    mission: Option<u64>,
    min_interval: Option<Duration>,
) {
    let min_interval = min_interval.unwrap_or(Duration::ZERO);
    let mut dropped = 0u64;
    let mut events: Vec<EventFrame> = Vec::new();
    let mut pending: Option<Arc<Batch>> = None;
    let mut next_send = Instant::now();
    loop {
        let waiting = pending.is_some();
        tokio::select! {
            received = rx.recv() => match received {
                Ok(batch) => {
                    let Some(frame) = batch.for_stream(mission) else { continue };
                    events.extend(frame.events.iter().cloned());
                    if events.len() > MAX_PENDING_EVENTS {
                        let excess = events.len() - MAX_PENDING_EVENTS;
                        events.drain(..excess);
                        dropped += excess as u64;
                    }
                    pending = Some(batch);
                }
                Err(RecvError::Lagged(n)) => {
                    dropped += n;
                    continue;
                }
                Err(RecvError::Closed) => break,
            },
            () = tokio::time::sleep_until(next_send), if waiting => {}
            incoming = socket.recv() => match incoming {
                None | Some(Err(_) | Ok(Message::Close(_))) => break,
                Some(Ok(_)) => continue,
            },
        }
        let Some(batch) = pending.as_ref() else { continue };
        if Instant::now() < next_send {
            continue;
        }
        let Some(frame) = batch.for_stream(mission) else { continue };
        let out = Outgoing {
            seq: frame.seq,
            mission: frame.mission,
            built_unix_ms: frame.built_unix_ms,
            oldest_sample_unix_ms: frame.oldest_sample_unix_ms,
            dropped,
            agents: &frame.agents,
            events: &events,
        };
        if !send_json(&mut socket, &out).await {
            break;
        }
        events.clear();
        pending = None;
        next_send = Instant::now() + min_interval;
    }
}

/// Progress of one campaign.
#[utoipa::path(get, path = "/api/campaigns/{id}/progress", tag = "campaigns",
    params(("id" = u64, Path, description = "Campaign number")),
    responses(
        (status = 101, description = "WebSocket of JSON CampaignProgress messages: the current one at once, then the latest \
        on every change, the last with state done or failed, then a close"),
        (status = 400, description = "Not a WebSocket upgrade, or not a campaign number",
            body = crate::error::Problem, content_type = "application/problem+json"),
        (status = 404, body = crate::error::Problem, content_type = "application/problem+json"),
    ))]
pub async fn campaign_progress(
    _auth: TelemetryAuthorized,
    State(app): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    ws: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, AppError> {
    let id = campaign_id(&id)?;
    let ws = upgrade(&headers, ws)?;
    let rx =
        app.campaigns.progress(id).ok_or_else(|| AppError::NotFound(format!("campaign {id} not found")))?;
    Ok(ws.protocols([TELEMETRY_PROTOCOL]).on_upgrade(move |socket| progress_client(socket, rx)))
}

/// One progress client: ends after the final message, or when the client goes away.
async fn progress_client(mut socket: WebSocket, mut rx: watch::Receiver<CampaignProgress>) {
    loop {
        let progress = rx.borrow_and_update().clone();
        if !send_json(&mut socket, &progress).await {
            return;
        }
        if progress.state != CampaignState::Running {
            break;
        }
        tokio::select! {
            changed = rx.changed() => {
                // The flying thread always sends its final state before it lets go of the
                // channel: what it left is sent once more, and the stream ends.
                if changed.is_err() && rx.borrow().state == CampaignState::Running {
                    break;
                }
            }
            incoming = socket.recv() => match incoming {
                None | Some(Err(_) | Ok(Message::Close(_))) => return,
                Some(Ok(_)) => {}
            },
        }
    }
    let _ = socket.send(Message::Close(None)).await;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_accepts_hz_and_refuses_the_rest() {
        assert_eq!(rate(None).unwrap(), None);
        assert_eq!(rate(Some("hz=20")).unwrap(), Some(Duration::from_millis(50)));
        assert!(matches!(rate(Some("hz=0")), Err(AppError::Invalid { .. })));
        assert!(matches!(rate(Some("hz=NaN")), Err(AppError::Invalid { .. })));
        assert!(matches!(rate(Some("hz=fast")), Err(AppError::Malformed { .. })));
        assert!(matches!(rate(Some("rate=3")), Err(AppError::Malformed { .. })));
    }
}
