//! Campaign farming (`swarm campaign --connect` and `swarm worker`): keys and messages.
//!
//! | key | payload | who declares it |
//! |---|---|---|
//! | `swarm/{prefix}/campaign/worker/{id}` | `CampaignTask` -> `CampaignResult` | worker queryable |
//! | `swarm/{prefix}/campaign/presence/{id}` | none (liveliness token) | worker |
//!
//! A task carries the whole campaign as TOML text (the farmer's validated configuration,
//! written back out) and a range of sample indices; the worker rebuilds and validates the
//! campaign and flies the range. Every number of the result is an `f64` as computed (postcard:
//! 8 bytes little-endian), so a merged campaign equals a local one byte for byte. Worker ids
//! share [`AgentId`]'s syntax (a canonical `u32`).
//!
//! ```
//! use wire::campaign::CampaignKey;
//! use wire::{AgentId, Prefix};
//!
//! let prefix: Prefix = "lab".parse().unwrap();
//! let key = CampaignKey::Worker { prefix: prefix.clone(), worker: AgentId(4) };
//! assert_eq!(key.to_string(), "swarm/lab/campaign/worker/4");
//! assert_eq!("swarm/lab/campaign/presence/4".parse::<CampaignKey>().unwrap(),
//!            CampaignKey::Presence { prefix, worker: AgentId(4) });
//! ```

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::bounds::{BoundError, Bounded};
use crate::codec::wire_messages;
use crate::ids::{AgentId, Prefix};
use crate::keys::{KeyError, ROOT};

/// Longest campaign text a task may carry (bytes; `sim::campaign::config::MAX_TEXT_BYTES`).
pub const MAX_CAMPAIGN_BYTES: usize = 64 * 1024;
/// Most samples one task asks for (the farmer sends far fewer, so a lost worker costs little).
pub const MAX_TASK_SAMPLES: u32 = 4096;
/// Most drawn values per sample (the flight core has 30 parameters).
pub const MAX_VALUES: usize = 64;
/// Most flights per sample: one per compared controller (`sim`: at most 8).
pub const MAX_FLIGHTS: usize = 8;

/// A key of campaign farming.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum CampaignKey {
    /// The worker's queryable: `CampaignTask` in, one `CampaignResult` reply (or an error reply
    /// with a UTF-8 reason).
    Worker { prefix: Prefix, worker: AgentId },
    /// The worker's liveliness token: present while it can take tasks.
    Presence { prefix: Prefix, worker: AgentId },
}

impl CampaignKey {
    /// `swarm/{prefix}/campaign/presence/*`: every worker's token, for the farmer.
    #[must_use]
    pub fn presence_pattern(prefix: &Prefix) -> String {
        format!("{ROOT}/{prefix}/campaign/presence/*")
    }

    #[must_use]
    pub fn worker(&self) -> AgentId {
        match self {
            Self::Worker { worker, .. } | Self::Presence { worker, .. } => *worker,
        }
    }

    #[cfg(feature = "session")]
    pub fn to_keyexpr(&self) -> Result<zenoh::key_expr::KeyExpr<'static>, KeyError> {
        let key = self.to_string();
        zenoh::key_expr::KeyExpr::try_from(key.clone())
            .map_err(|e| KeyError::Zenoh { key, reason: e.to_string() })
    }
}

impl fmt::Display for CampaignKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Worker { prefix, worker } => write!(f, "{ROOT}/{prefix}/campaign/worker/{worker}"),
            Self::Presence { prefix, worker } => write!(f, "{ROOT}/{prefix}/campaign/presence/{worker}"),
        }
    }
}

impl FromStr for CampaignKey {
    type Err = KeyError;
    fn from_str(key: &str) -> Result<Self, Self::Err> {
        let unknown = || KeyError::Unknown { key: key.to_owned() };
        let id_error = |source| KeyError::Id { key: key.to_owned(), source };
        let segments: Vec<&str> = key.split('/').collect();
        let [root, prefix, "campaign", kind, id] = segments.as_slice() else { return Err(unknown()) };
        if *root != ROOT {
            return Err(unknown());
        }
        let prefix = Prefix::new(*prefix).map_err(id_error)?;
        let worker = id.parse::<AgentId>().map_err(id_error)?;
        match *kind {
            "worker" => Ok(Self::Worker { prefix, worker }),
            "presence" => Ok(Self::Presence { prefix, worker }),
            _ => Err(unknown()),
        }
    }
}

/// Farmer -> worker: fly samples `first .. first + count` of `campaign`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignTask {
    /// The campaign as TOML, at most [`MAX_CAMPAIGN_BYTES`].
    pub campaign: String,
    pub first: u64,
    /// 1 to [`MAX_TASK_SAMPLES`].
    pub count: u32,
}

/// What a campaign keeps of one flight (`sim::campaign::FlightMetrics`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlightRow {
    pub rmse_m: f64,
    pub peak_m: f64,
    pub recovery_s: f64,
    pub min_separation_m: f64,
    pub finite: bool,
}

/// One sample: its drawn values and one flight per controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleRow {
    pub sample: u64,
    pub values: Vec<f64>,
    pub flights: Vec<FlightRow>,
}

/// Worker -> farmer: the task's samples, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignResult {
    pub rows: Vec<SampleRow>,
}

wire_messages! {
    CampaignTask => "CampaignTask",
    CampaignResult => "CampaignResult",
}

fn fail(field: &str, reason: String) -> BoundError {
    BoundError { field: field.to_owned(), reason }
}

impl Bounded for CampaignTask {
    fn check_bounds(&self) -> Result<(), BoundError> {
        if self.campaign.len() > MAX_CAMPAIGN_BYTES {
            return Err(fail(
                "campaign",
                format!("{} bytes, at most {MAX_CAMPAIGN_BYTES}", self.campaign.len()),
            ));
        }
        if !(1..=MAX_TASK_SAMPLES).contains(&self.count) {
            return Err(fail("count", format!("{}, must be 1 to {MAX_TASK_SAMPLES}", self.count)));
        }
        if self.first.checked_add(u64::from(self.count)).is_none() {
            return Err(fail("first", format!("{} + count overflows", self.first)));
        }
        Ok(())
    }
}

/// NaN and infinities are meaningful here (not measured, never recovered), so only the
/// sizes are bounded.
impl Bounded for CampaignResult {
    fn check_bounds(&self) -> Result<(), BoundError> {
        if self.rows.len() > MAX_TASK_SAMPLES as usize {
            return Err(fail("rows", format!("{}, at most {MAX_TASK_SAMPLES}", self.rows.len())));
        }
        for r in &self.rows {
            if r.values.len() > MAX_VALUES || r.flights.len() > MAX_FLIGHTS {
                return Err(fail(
                    "rows",
                    format!(
                        "sample {}: {} values, {} flights (at most {MAX_VALUES}, {MAX_FLIGHTS})",
                        r.sample,
                        r.values.len(),
                        r.flights.len()
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{decode, encode};

    fn hex(bytes: &[u8]) -> String {
        bytes.iter().map(|b| format!("{b:02x}")).collect()
    }

    #[test]
    fn keys_round_trip_and_strangers_are_refused() {
        let prefix: Prefix = "lab".parse().expect("prefix");
        for key in [
            CampaignKey::Worker { prefix: prefix.clone(), worker: AgentId(0) },
            CampaignKey::Presence { prefix: prefix.clone(), worker: AgentId(77) },
        ] {
            assert_eq!(key.to_string().parse::<CampaignKey>(), Ok(key.clone()));
        }
        for bad in [
            "swarm/lab/campaign/other/1",
            "swarm/lab/campaign/worker/01",
            "x/lab/campaign/worker/1",
            "swarm/lab/agent/1/state",
        ] {
            assert!(bad.parse::<CampaignKey>().is_err(), "{bad}");
        }
        assert_eq!(CampaignKey::presence_pattern(&prefix), "swarm/lab/campaign/presence/*");
    }

    /// The bytes of WIRE.md section "Campaign farming".
    #[test]
    fn task_and_result_have_the_documented_encoding() {
        let task = CampaignTask { campaign: "samples = 2\n".into(), first: 300, count: 16 };
        assert_eq!(hex(&encode(&task)), "040c73616d706c6573203d20320aac0210");
        let result = CampaignResult {
            rows: vec![SampleRow {
                sample: 300,
                values: vec![1.5],
                flights: vec![FlightRow {
                    rmse_m: 0.25,
                    peak_m: 0.5,
                    recovery_s: f64::INFINITY,
                    min_separation_m: 2.0,
                    finite: true,
                }],
            }],
        };
        assert_eq!(
            hex(&encode(&result)),
            "0401ac0201000000000000f83f01000000000000d03f000000000000e03f000000000000f07f000000000000004001"
        );
        let doc =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../WIRE.md")).expect("WIRE.md");
        assert!(doc.contains("040c73616d706c6573203d20320aac0210"), "WIRE.md task example is stale");
        assert!(doc.contains("0401ac0201000000000000f83f01"), "WIRE.md result example is stale");
        assert_eq!(decode::<CampaignTask>(&encode(&task)), Ok(task));
        let back = decode::<CampaignResult>(&encode(&result)).expect("decodes");
        assert_eq!(back, result);
    }

    #[test]
    fn bounds_refuse_oversized_tasks_and_results() {
        let task = CampaignTask { campaign: String::new(), first: 0, count: 1 };
        assert!(task.check_bounds().is_ok());
        assert!(CampaignTask { count: 0, ..task.clone() }.check_bounds().is_err());
        assert!(CampaignTask { count: MAX_TASK_SAMPLES + 1, ..task.clone() }.check_bounds().is_err());
        assert!(CampaignTask { first: u64::MAX, ..task.clone() }.check_bounds().is_err());
        assert!(CampaignTask { campaign: "x".repeat(MAX_CAMPAIGN_BYTES + 1), ..task }
            .check_bounds()
            .is_err());
        let row = SampleRow { sample: 0, values: vec![0.0; MAX_VALUES + 1], flights: vec![] };
        assert!(CampaignResult { rows: vec![row] }.check_bounds().is_err());
    }
}
