//! `GET /api/missions/{id}/recording.mcap`: the mission's MCAP recording, finished or still
//! being written (then the part written so far, sealed into a valid file without summary).
//! Streamed from disk in blocks, never held whole in memory.

use axum::body::{Body, Bytes};
use axum::extract::{Path, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use futures_util::stream;
use tokio::io::AsyncReadExt;

use super::{AppState, Authorized};
use crate::api::missions::mission_id;
use crate::error::{AppError, Problem};
use crate::recorder::seal;

/// Bytes read from disk per block of the response.
const BLOCK: usize = 64 * 1024;

/// The MCAP recording of one mission.
#[utoipa::path(get, path = "/api/missions/{id}/recording.mcap", tag = "missions",
    params(("id" = u64, Path, description = "Mission number")),
    responses(
        (status = 200, description = "An MCAP file (raw wire channels and Foxglove's decoded ones): with summary and \
            index once the mission's recording is finished, without summary (read from the start) while it is \
            still being written. At most the recorder's byte budget (--record-max-bytes).",
            content_type = "application/octet-stream", body = Vec<u8>),
        (status = 400, description = "Not a mission number", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
        (status = 404, description = "No recording of this mission (unknown, recording off, or deleted for the disk \
            budget)", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn recording(
    _auth: Authorized,
    State(app): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, AppError> {
    let id = mission_id(&id)?;
    let not_found = || AppError::NotFound(format!("no recording of mission {id}"));
    let Some(recorder) = app.extras.recorder.as_ref() else { return Err(not_found()) };
    let Some(served) = recorder.file(id).await? else { return Err(not_found()) };
    // Deleted for the budget after the recorder answered: as if it had been a moment earlier.
    let file = tokio::fs::File::open(&served.path).await.map_err(|_| not_found())?;
    let trailer = if served.live { seal::trailer() } else { Vec::new() };
    let total = served.len + trailer.len() as u64;
    // State: the rest of the file (none after an error), then the trailer.
    let blocks = stream::unfold((Some(file.take(served.len)), trailer), |(file, trailer)| async move {
        let Some(mut file) = file else {
            return (!trailer.is_empty()).then(|| (Ok(Bytes::from(trailer)), (None, Vec::new())));
        };
        let mut block = vec![0u8; BLOCK];
        match file.read(&mut block).await {
            Ok(0) => (!trailer.is_empty()).then(|| (Ok(Bytes::from(trailer)), (None, Vec::new()))),
            Ok(n) => {
                block.truncate(n);
                Some((Ok(Bytes::from(block)), (Some(file), trailer)))
            }
            Err(e) => Some((Err(e), (None, Vec::new()))),
        }
    });
    let mut response = (StatusCode::OK, Body::from_stream(blocks)).into_response();
    let headers = response.headers_mut();
    headers.insert(header::CONTENT_TYPE, HeaderValue::from_static("application/octet-stream"));
    headers.insert(header::CONTENT_LENGTH, HeaderValue::from(total));
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"mission-{id}.mcap\"")) {
        headers.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(response)
}
