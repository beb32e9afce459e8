//! The JSON answers of `/api/campaigns...` (the request body is `sim`'s own campaign
//! configuration: [`sim::campaign::CampaignConfig`], its schema in [`super::campaign_schema`]).
//! Numbers that are not finite (a quantile of no flights, a recovery that never came) are
//! `null`.

use serde::Serialize;
use sim::campaign::summary::{stats, Rate, Stats, Summary};
use utoipa::ToSchema;

/// Where a campaign is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum CampaignState {
    Running,
    Done,
    Failed,
}

/// How far a campaign is: the WebSocket message of `GET /api/campaigns/{id}/progress`, and the
/// head of every campaign answer.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct CampaignProgress {
    pub id: u64,
    pub state: CampaignState,
    /// Samples flown so far (every controller flew each of them).
    pub done: u64,
    pub total: u64,
    /// The compared controllers, in the campaign's order (the CSV's and the summary's).
    pub controllers: Vec<String>,
    /// Seconds since the campaign started (until it finished, once it has).
    pub elapsed_s: f64,
    /// Seconds left at the rate so far; `null` before the first samples and once finished.
    pub eta_s: Option<f64>,
    /// Why the campaign failed (`state = failed` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// The answer to `POST /api/campaigns`.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct CampaignCreated {
    pub id: u64,
    /// `/api/campaigns/{id}`: status and, once done, the summary.
    pub location: String,
    /// `/api/campaigns/{id}/progress`: the WebSocket of [`CampaignProgress`] messages.
    pub progress: String,
    pub samples: u64,
    pub controllers: Vec<String>,
}

/// `GET /api/campaigns/{id}`.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct CampaignDetail {
    pub progress: CampaignProgress,
    /// Once `state = done`; `null` before and when it failed.
    pub summary: Option<CampaignSummary>,
}

/// What a finished campaign's numbers add up to (the tables of the CLI's CAMPAIGN.md).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct CampaignSummary {
    pub samples: u64,
    /// The success bound on the after-transient formation RMSE [m].
    pub rmse_bound_m: f64,
    /// The success bound on the smallest separation [m], when the campaign set one.
    pub min_separation_m: Option<f64>,
    /// The sampled parameters, in the CSV's column order.
    pub params: Vec<String>,
    pub controllers: Vec<ControllerResult>,
    /// Every pair of controllers, flown in the same worlds.
    pub paired: Vec<PairedResult>,
    /// Names under `/api/campaigns/{id}/figures/`: `cdf.svg`, `sensitivity.svg`, `vs_{param}.svg`.
    pub figures: Vec<String>,
}

/// One controller over every sample.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct ControllerResult {
    pub name: String,
    /// Fraction of the worlds in which every success bound held, with its 95 % Wilson interval.
    pub success: RateBody,
    /// Worst follower's RMS formation error after the transient [m].
    pub rmse_after_m: StatsBody,
    /// Worst follower's peak formation error after the transient [m].
    pub peak_after_m: StatsBody,
    /// Worst pulse recovery time [s]; `infinite` counts the flights that never recovered.
    pub recovery_s: StatsBody,
    /// Smallest distance between two vehicles over the flight [m].
    pub min_separation_m: StatsBody,
    /// Spearman's rho of each parameter (in `params` order) against this controller's RMSE.
    pub sensitivity: Vec<Option<f64>>,
}

/// A proportion with its 95 % Wilson score interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct RateBody {
    pub rate: Option<f64>,
    pub lo: Option<f64>,
    pub hi: Option<f64>,
    pub n: u64,
}

/// Distribution of one metric (nearest-rank quantiles; unmeasured values left out).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct StatsBody {
    /// Finite values counted.
    pub n: u64,
    /// Infinite values (counted as the worst in the quantiles).
    pub infinite: u64,
    pub mean: Option<f64>,
    pub p50: Option<f64>,
    pub p90: Option<f64>,
    pub p99: Option<f64>,
    pub max: Option<f64>,
}

/// How often `a` had the smaller RMSE than `b` in the same world (ties count half).
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct PairedResult {
    pub a: String,
    pub b: String,
    pub a_better: RateBody,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

impl From<Rate> for RateBody {
    fn from(r: Rate) -> Self {
        Self { rate: finite(r.rate), lo: finite(r.lo), hi: finite(r.hi), n: r.n as u64 }
    }
}

impl From<Stats> for StatsBody {
    fn from(s: Stats) -> Self {
        Self {
            n: s.n as u64,
            infinite: s.infinite as u64,
            mean: finite(s.mean),
            p50: finite(s.p50),
            p90: finite(s.p90),
            p99: finite(s.p99),
            max: finite(s.max),
        }
    }
}

impl CampaignSummary {
    /// The summary of `s`, whose figures are `figures` (their names).
    #[must_use]
    pub fn new(s: &Summary, figures: Vec<String>) -> Self {
        let names: Vec<String> = s.controllers.iter().map(ToString::to_string).collect();
        let controllers = names
            .iter()
            .enumerate()
            .map(|(c, name)| ControllerResult {
                name: name.clone(),
                success: s.success(c).into(),
                rmse_after_m: stats(s.flights(c).map(|f| f.rmse_m)).into(),
                peak_after_m: stats(s.flights(c).map(|f| f.peak_m)).into(),
                recovery_s: stats(s.flights(c).map(|f| f.recovery_s)).into(),
                min_separation_m: stats(s.flights(c).map(|f| f.min_separation_m)).into(),
                sensitivity: s.sensitivity(c).into_iter().map(finite).collect(),
            })
            .collect();
        let mut paired = Vec::new();
        for a in 0..names.len() {
            for b in a + 1..names.len() {
                paired.push(PairedResult {
                    a: names[a].clone(),
                    b: names[b].clone(),
                    a_better: s.wins(a, b).into(),
                });
            }
        }
        Self {
            samples: s.samples() as u64,
            rmse_bound_m: s.rmse_bound_m,
            min_separation_m: s.min_separation_m,
            params: s.param_names.iter().map(ToString::to_string).collect(),
            controllers,
            paired,
            figures,
        }
    }
}
