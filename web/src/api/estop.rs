//! `POST /api/estop`: the emergency stop, published straight to the agents on
//! `swarm/{prefix}/estop` (they subscribe themselves), so it works with the coordinator dead.
//! An e-stop has no reply: it is re-published every 250 ms until each agent it is for shows in
//! its state that it no longer flies, within the service's command timeout
//! (`--command-timeout-ms`), as `swarm estop` does; the answer says who did not.

use axum::body::Bytes;
use axum::extract::State;
use axum::http::StatusCode;
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use wire::{AgentId, EStop, EStopAction};

use super::{AppState, Authorized};
use crate::error::{AppError, Problem};
use crate::validate;

/// Who stops and how; `{}` lands every agent of the prefix.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct EStopBody {
    /// Only these agents (at most 4096 ids); absent for every agent of the prefix.
    #[serde(default, deserialize_with = "super::body::integers")]
    pub agents: Option<Vec<u32>>,
    /// Cut the rotors instead of landing: the vehicles fall.
    #[serde(default)]
    pub cut: bool,
}

/// What was published, and who acknowledged it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct EStopSent {
    /// `"land"` or `"cut"`.
    pub action: &'static str,
    /// The agents concerned; `null` for every agent of the prefix (those present when sent).
    pub agents: Option<Vec<u32>>,
    /// Every agent it is for showed a mode that no longer flies (landing, landed, done, idle).
    pub acknowledged: bool,
    /// The agents that did not within the command timeout (re-published until then); empty
    /// when `acknowledged`. Agents latch an e-stop, so sending it again is harmless.
    pub unacknowledged: Vec<u32>,
}

/// The wire message of a body, bounded: at most [`EStop::MAX_AGENTS`] ids.
pub fn to_wire(body: &EStopBody) -> Result<EStop, AppError> {
    if body.agents.as_ref().is_some_and(|ids| ids.len() > EStop::MAX_AGENTS) {
        return Err(AppError::invalid("agents", format!("at most {} ids", EStop::MAX_AGENTS)));
    }
    Ok(EStop {
        agents: body.agents.as_ref().map(|ids| ids.iter().copied().map(AgentId).collect()),
        action: if body.cut { EStopAction::Cut } else { EStopAction::Land },
    })
}

/// Emergency stop: every agent (or the listed ones) lands at once, or drops with `cut`.
#[utoipa::path(post, path = "/api/estop", tag = "agents", request_body = EStopBody,
    responses(
        (status = 200, description = "Published, and acknowledged by every agent it is for (its mode no longer \
            flies)", body = EStopSent),
        (status = 202, description = "Published again and again within the command timeout, but not every agent \
            acknowledged it: `unacknowledged` lists them (absent, unreachable, or not yet landing)", body = EStopSent),
        (status = 400, description = "Malformed body or unknown field", body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "Too many ids", body = Problem, content_type = "application/problem+json"),
        (status = 503, description = "Could not publish", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn estop(
    _auth: Authorized,
    State(app): State<AppState>,
    body: Bytes,
) -> Result<(StatusCode, Json<EStopSent>), AppError> {
    // The body is required, as the schema says; `{}` is the shortest e-stop (every agent lands).
    if body.is_empty() {
        return Err(AppError::Malformed {
            field: "body".into(),
            reason: "a JSON body is required ({} lands every agent)".into(),
        });
    }
    let request: EStopBody = validate::parse(&body)?;
    let message = to_wire(&request)?;
    let missing = app.link.estop(message).await.map_err(|e| AppError::Unavailable(e.to_string()))?;
    let action = if request.cut { "cut" } else { "land" };
    let status = if missing.is_empty() { StatusCode::OK } else { StatusCode::ACCEPTED };
    let unacknowledged = missing.into_iter().map(|a| a.0).collect();
    let acknowledged = status == StatusCode::OK;
    Ok((status, Json(EStopSent { action, agents: request.agents, acknowledged, unacknowledged })))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_integers_also_when_written_with_a_fraction() {
        let body: EStopBody = validate::parse(br#"{"agents": [2.0, 3]}"#).expect("integral");
        assert_eq!(body.agents, Some(vec![2, 3]));
        assert!(validate::parse::<EStopBody>(br#"{"agents": [2.5]}"#).is_err());
        assert!(validate::parse::<EStopBody>(br#"{"agents": [4294967296]}"#).is_err());
    }

    #[test]
    fn a_body_becomes_the_bounded_wire_message() {
        let all = to_wire(&EStopBody::default()).expect("every agent");
        assert_eq!(all, EStop { agents: None, action: EStopAction::Land });
        let some = to_wire(&EStopBody { agents: Some(vec![2, 3]), cut: true }).expect("two");
        assert_eq!(some, EStop { agents: Some(vec![AgentId(2), AgentId(3)]), action: EStopAction::Cut });
        let too_many = EStopBody { agents: Some(vec![1; EStop::MAX_AGENTS + 1]), cut: false };
        assert!(to_wire(&too_many).is_err());
    }
}
