//! The offline study: scenarios, the runner, metrics, logs, figures and the report.
//!
//! # Layout
//! - [`reference`]: leader references (the paper's climbing circles; smooth segment chains
//!   for the flight tests).
//! - [`scenario`]: named scenarios and circumstances (MODEL.md section 7).
//! - [`mission`]: [`RunSpec`], a fully resolved run, and the agents it builds.
//! - [`fleet`]: one agent (vehicle + controller + disturbance) and the delayed,
//!   sample-and-hold leader link; shared with the distributed runtime.
//! - [`runner`]: the step loop and the [`runner::Observer`] hook.
//! - [`batch`]: the batched core, many worlds at once (struct of arrays), each bit for bit
//!   what [`runner`] flies; what campaigns and `swarm reproduce` use for metrics.
//! - [`metrics`]: streaming metrics of MODEL.md section 8.
//! - [`log`]: the CSV log, decimated to a chosen rate.
//! - [`figures`]: SVG figures (the path in three projections, yaw, distance) and [`figures::chart`].
//! - [`svg`]: the one axis, tick and legend helper every SVG figure uses.
//! - [`output`]: one run written to a directory (log, metrics, figures), atomically.
//! - [`config`]: the TOML run configuration, validated into a [`RunSpec`].
//! - [`campaign`]: robustness campaigns over sampled worlds (`swarm campaign`).
//! - [`study`]: `swarm reproduce`, the whole matrix in parallel, and REPORT.md.
//! - [`targets`]: REPORT.md's verdict on hinf-i and the L2-gain certificate lines.
//! - [`sweep`]: the offline delay and loss sweeps, the delay margin and their plots (issue 12).

pub mod batch;
pub mod campaign;
pub mod config;
pub mod figures;
pub mod fleet;
pub mod log;
pub mod metrics;
pub mod mission;
pub mod output;
pub mod reference;
pub mod runner;
pub mod scenario;
pub mod study;
pub mod svg;
pub mod sweep;
pub mod targets;

pub use mission::{ControllerKind, RunSpec};
pub use scenario::{Circumstance, Scenario};
