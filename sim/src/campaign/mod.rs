//! Robustness campaigns: thousands of sampled worlds (mass, inertia, rotor coefficients,
//! pulses, wind and gusts, attitude disturbance, start offsets, delay, exchange period,
//! gamma and weights), every compared controller flying each of them.
//!
//! # Layout
//! - [`config`]: the campaign file, validated into a [`Campaign`]; sample `i` into runs.
//! - [`dist`]: uniform, truncated normal, choice and fixed distributions.
//! - [`params`]: the sampleable parameters, their bounds, and a drawn set as a world.
//! - [`rng`]: the counter-based generator (sample `i` is the same on any thread or machine).
//! - [`eval`]: flying runs ([`eval::evaluate`]) and samples ([`eval::outcomes`]).
//! - [`summary`]: quantiles, success and paired win rates, sensitivity.
//! - [`report`]: CAMPAIGN.md and the SVG figures.
//! - [`run`]: the chunked driver that streams `samples.csv` (and `samples.arrow`) in sample order.
//! - [`arrow`]: the Arrow IPC file writer behind `samples.arrow`.

pub mod arrow;
pub mod config;
pub mod dist;
pub mod eval;
pub mod params;
pub mod report;
pub mod rng;
pub mod run;
pub mod summary;

pub use config::{Campaign, CampaignConfig, CampaignError};
pub use eval::{FlightMetrics, SampleOutcome};
