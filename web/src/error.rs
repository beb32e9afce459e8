//! [`AppError`]: every way a request can fail, rendered as an RFC 9457 problem document
//! (`application/problem+json`) that names the field and the reason. Bad input is always a
//! 4xx; only a failure of this service itself is a 5xx, and its cause is logged, not sent.

use axum::http::{header, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use utoipa::ToSchema;

/// Media type of every error body.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// The body of every error response (RFC 9457).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Problem {
    /// A URI-like tag of the problem kind, e.g. `/problems/invalid-field`.
    #[serde(rename = "type")]
    pub kind: String,
    /// Short human summary of the kind.
    pub title: String,
    /// HTTP status, repeated for clients that only keep the body.
    pub status: u16,
    /// What exactly is wrong.
    pub detail: String,
    /// The offending request field as a dotted path (`formation.followers[1].d_m`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
}

/// Why a request failed.
#[derive(Debug, thiserror::Error)]
pub enum AppError {
    /// The body is not JSON, or does not have the expected shape (unknown field, wrong type).
    #[error("{field}: {reason}")]
    Malformed { field: String, reason: String },
    /// The body has the right shape, but a value is not acceptable.
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
    /// The coordinator refused the request.
    #[error("the coordinator refused: {0}")]
    Refused(String),
    #[error("mission {0} not found")]
    MissionNotFound(u64),
    #[error("{0}")]
    NotFound(String),
    /// The request conflicts with the state of a mission or the swarm (a report of a running
    /// mission, an unknown leader).
    #[error("{0}")]
    Conflict(String),
    #[error("missing or wrong bearer token")]
    Unauthorized,
    /// The coordinator did not answer (not running, or too slow).
    #[error("the coordinator did not answer: {0}")]
    Unavailable(String),
    /// A failure of this service; the cause is logged, the client sees a generic message.
    #[error("internal error")]
    Internal(String),
    /// The body is larger than [`crate::api::MAX_BODY_BYTES`].
    #[error("the body is larger than {0} bytes")]
    TooLarge(usize),
}

impl AppError {
    pub fn invalid(field: impl Into<String>, reason: impl ToString) -> Self {
        Self::Invalid { field: field.into(), reason: reason.to_string() }
    }

    /// Status, problem type and title.
    fn kind(&self) -> (StatusCode, &'static str, &'static str) {
        match self {
            Self::Malformed { .. } => (StatusCode::BAD_REQUEST, "malformed-body", "Malformed request body"),
            Self::Invalid { .. } => (StatusCode::UNPROCESSABLE_ENTITY, "invalid-field", "Invalid field"),
            // The web checked every value first, so what the coordinator still refuses depends
            // on the swarm's state (agents live, a mission running): a conflict, not bad input.
            Self::Refused(_) => (StatusCode::CONFLICT, "refused", "Refused by the coordinator"),
            Self::MissionNotFound(_) | Self::NotFound(_) => (StatusCode::NOT_FOUND, "not-found", "Not found"),
            Self::Conflict(_) => (StatusCode::CONFLICT, "conflict", "Conflict"),
            Self::Unauthorized => (StatusCode::UNAUTHORIZED, "unauthorized", "Unauthorized"),
            Self::Unavailable(_) => {
                (StatusCode::SERVICE_UNAVAILABLE, "coordinator-unavailable", "Coordinator unavailable")
            }
            Self::Internal(_) => (StatusCode::INTERNAL_SERVER_ERROR, "internal", "Internal error"),
            Self::TooLarge(_) => (StatusCode::PAYLOAD_TOO_LARGE, "too-large", "Body too large"),
        }
    }

    /// The problem document for this error.
    #[must_use]
    pub fn problem(&self) -> Problem {
        let (status, kind, title) = self.kind();
        let (field, detail) = match self {
            Self::Malformed { field, reason } | Self::Invalid { field, reason } => {
                (Some(field.clone()), format!("{field}: {reason}"))
            }
            other => (None, other.to_string()),
        };
        Problem {
            kind: format!("/problems/{kind}"),
            title: title.to_string(),
            status: status.as_u16(),
            detail,
            field,
        }
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        if let Self::Internal(cause) = &self {
            tracing::error!(%cause, "request failed");
        }
        let problem = self.problem();
        let status = StatusCode::from_u16(problem.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
        let mut response = (status, axum::Json(problem)).into_response();
        response.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
        if matches!(self, Self::Unauthorized) {
            response.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        response
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn problems_name_the_field_and_map_to_4xx() {
        let p = AppError::invalid("formation.spacing_m", "must be > 0").problem();
        assert_eq!(p.status, 422);
        assert_eq!(p.field.as_deref(), Some("formation.spacing_m"));
        assert!(p.detail.contains("must be > 0"));
        assert_eq!(AppError::MissionNotFound(3).problem().status, 404);
        assert_eq!(
            AppError::Malformed { field: "x".into(), reason: "unknown field".into() }.problem().status,
            400
        );
    }
}
