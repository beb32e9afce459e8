//! `GET /api/missions/{id}/history`: what the dashboard plots, recorded since the mission's
//! first sample, so that a page opened late starts its plots at the mission's start. The
//! samples come from the telemetry's bounded per-mission history
//! ([`crate::telemetry::state::HISTORY_PERIOD_S`], thinned beyond its caps) and are downsampled
//! here to at most `max_points` per agent, keeping the first and the newest sample.

use axum::extract::{Path, RawQuery, State};
use axum::Json;
use serde::Serialize;
use utoipa::ToSchema;

use super::missions::mission_id;
use super::{AppState, Authorized};
use crate::error::{AppError, Problem};
use crate::telemetry::frame::role_name;
use crate::telemetry::HistSample;

/// Samples per agent a client may ask for: two keep the first and the newest; the upper end
/// bounds the answer (about 100 bytes a sample, 21 agents: 10 MB at most).
pub const MIN_HISTORY_POINTS: usize = 2;
pub const MAX_HISTORY_POINTS: usize = 5000;
/// Samples per agent when the query does not say.
pub const DEFAULT_HISTORY_POINTS: usize = 2000;

/// One recorded sample of one agent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct HistoryPoint {
    /// Mission time (s).
    pub t_s: f64,
    /// Position `[x, y, z]` (m, world frame, z up).
    pub p_m: [f64; 3],
    pub formation_error_m: Option<f64>,
    /// `|p_L - p_F|` to the mission's leader (m); none for the leader itself.
    pub leader_distance_m: Option<f64>,
}

/// One agent's samples, oldest first.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct AgentHistoryBody {
    pub id: u32,
    /// `"leader"` or `"follower"`, as of its newest sample.
    pub role: String,
    /// Samples this service holds for it; `samples` has `min(recorded, max_points)`.
    pub recorded: usize,
    pub samples: Vec<HistoryPoint>,
}

/// A mission's recorded history.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct MissionHistoryBody {
    pub mission: u64,
    pub lifecycle: Option<String>,
    pub epoch: u64,
    pub leader: Option<u32>,
    /// The bound applied to each agent's samples.
    pub max_points: usize,
    /// By agent id.
    pub agents: Vec<AgentHistoryBody>,
}

/// The `max_points` query parameter; [`DEFAULT_HISTORY_POINTS`] when absent.
pub fn max_points(query: Option<&str>) -> Result<usize, AppError> {
    let mut max = DEFAULT_HISTORY_POINTS;
    for pair in query.unwrap_or_default().split('&').filter(|p| !p.is_empty()) {
        let (name, value) = pair.split_once('=').unwrap_or((pair, ""));
        if name != "max_points" {
            return Err(AppError::Malformed {
                field: name.to_string(),
                reason: "unknown query parameter (only max_points is accepted)".into(),
            });
        }
        // An integer, also when written with a fraction, as JSON Schema's `integer` allows.
        let n: f64 =
            value.parse().ok().filter(|n: &f64| n.is_finite() && n.fract() == 0.0).ok_or_else(|| {
                AppError::Malformed {
                    field: "max_points".into(),
                    reason: format!("{value:?} is not an integer"),
                }
            })?;
        if !(MIN_HISTORY_POINTS as f64..=MAX_HISTORY_POINTS as f64).contains(&n) {
            return Err(AppError::invalid(
                "max_points",
                format!("must be in [{MIN_HISTORY_POINTS}, {MAX_HISTORY_POINTS}], got {value}"),
            ));
        }
        max = n as usize;
    }
    Ok(max)
}

/// At most `max` of `samples` (`max >= 2`), evenly spread over the indices, in order, the
/// first and the last always among them.
#[must_use]
pub fn downsample(samples: &[HistSample], max: usize) -> Vec<HistSample> {
    let n = samples.len();
    if n <= max {
        return samples.to_vec();
    }
    let last = n - 1;
    // Index i * last / (max - 1) for i in 0..max: strictly increasing because last >= max - 1.
    (0..max).map(|i| samples[i * last / (max - 1)]).collect()
}

fn point(s: &HistSample) -> HistoryPoint {
    HistoryPoint {
        t_s: s.t_s,
        p_m: s.p_m,
        formation_error_m: s.formation_error_m,
        leader_distance_m: s.leader_distance_m,
    }
}

/// A mission's recorded samples per agent, for plots that start at the mission's start.
#[utoipa::path(get, path = "/api/missions/{id}/history", tag = "missions",
    params(("id" = u64, Path, description = "Mission number"),
        ("max_points" = Option<u64>, Query, description = "Samples per agent at most (default 2000); the first and \
            the newest are always among them")),
    responses(
        (status = 200, body = MissionHistoryBody),
        (status = 400, description = "Not a mission number, max_points not an integer, or an unknown query parameter",
            body = Problem, content_type = "application/problem+json"),
        (status = 401, description = "Missing or wrong bearer token", body = Problem, content_type = "application/problem+json"),
        (status = 404, body = Problem, content_type = "application/problem+json"),
        (status = 422, description = "max_points out of range", body = Problem, content_type = "application/problem+json"),
    ),
    security((), ("bearer" = [])))]
pub async fn history(
    _auth: Authorized,
    State(app): State<AppState>,
    Path(id): Path<String>,
    RawQuery(query): RawQuery,
) -> Result<Json<MissionHistoryBody>, AppError> {
    let id = mission_id(&id)?;
    let max = max_points(query.as_deref())?;
    let Some(h) = app.telemetry.history(id).await? else {
        // Started here, no sample arrived yet: an empty history, not an unknown mission.
        let record = app.registry.get(id).ok_or(AppError::MissionNotFound(id))?;
        return Ok(Json(MissionHistoryBody {
            mission: id,
            lifecycle: None,
            epoch: record.created.epoch,
            leader: Some(record.created.leader),
            max_points: max,
            agents: Vec::new(),
        }));
    };
    let agents = h
        .agents
        .iter()
        .map(|(agent, a)| AgentHistoryBody {
            id: agent.0,
            role: role_name(a.role).into(),
            recorded: a.samples.len(),
            samples: downsample(&a.samples, max).iter().map(point).collect(),
        })
        .collect();
    Ok(Json(MissionHistoryBody {
        mission: id,
        lifecycle: h.snapshot.lifecycle.map(str::to_string),
        epoch: h.snapshot.epoch,
        leader: h.snapshot.leader.map(|a| a.0),
        max_points: max,
        agents,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(t_s: f64) -> HistSample {
        HistSample { t_s, p_m: [t_s, 0.0, 1.0], formation_error_m: None, leader_distance_m: None }
    }

    #[test]
    fn downsampling_keeps_order_the_first_and_the_newest() {
        let samples: Vec<HistSample> = (0..1001).map(|i| at(f64::from(i) * 0.05)).collect();
        for max in [2, 3, 7, 500, 1000] {
            let d = downsample(&samples, max);
            assert_eq!(d.len(), max);
            assert_eq!((d[0].t_s, d[max - 1].t_s), (0.0, 50.0), "max {max}");
            assert!(d.windows(2).all(|w| w[0].t_s < w[1].t_s), "max {max}");
        }
        assert_eq!(downsample(&samples[..5], 10), samples[..5].to_vec(), "fewer than max: all");
        // Evenly spread: 1001 samples to 11 is every hundredth.
        let d: Vec<f64> = downsample(&samples, 11).iter().map(|s| s.t_s).collect();
        assert_eq!(d, (0..11).map(|i| samples[i * 100].t_s).collect::<Vec<_>>());
    }

    #[test]
    fn max_points_is_bounded_and_named() {
        assert_eq!(max_points(None).unwrap(), DEFAULT_HISTORY_POINTS);
        assert_eq!(max_points(Some("max_points=2")).unwrap(), 2);
        assert_eq!(max_points(Some("max_points=300.0")).unwrap(), 300);
        for bad in ["max_points=1", "max_points=5001", "max_points=0"] {
            assert!(
                matches!(max_points(Some(bad)), Err(AppError::Invalid { field, .. }) if field == "max_points")
            );
        }
        for bad in ["max_points=abc", "max_points=2.5", "max_points=", "max_points=NaN"] {
            assert!(
                matches!(max_points(Some(bad)), Err(AppError::Malformed { field, .. }) if field == "max_points")
            );
        }
        assert!(matches!(max_points(Some("hz=3")), Err(AppError::Malformed { field, .. }) if field == "hz"));
    }
}
