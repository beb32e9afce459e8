//! The campaign file (`deny_unknown_fields`), validated into a [`Campaign`] before anything
//! runs; [`Campaign::sample`] turns sample `i` into one [`RunSpec`] per compared controller.
//!
//! ```toml
//! samples = 1000
//! seed = 1
//! controllers = ["hinf", "ibs"]   # every controller flies every sampled world
//! pulses_on = "all"               # all | leader: who the force pulses hit
//! # geometry = { d_m = 2.0, rho_rad = -0.5236, sigma_rad = 0.5236 }  # else the scenario's
//!
//! [mission]                       # the base mission: a run configuration (sim::config)
//! scenario = "path1"              # without controller, circumstance and log_hz;
//! followers = 1                   # sampled values replace its numbers
//! duration_s = 160.0
//! dt_s = 0.001
//! # [mission.hinf], [mission.ibs], [mission.hinf_i]
//!
//! [success]                       # a sample succeeds when every bound holds
//! formation_rmse_after_m = 0.05
//! min_separation_m = 0.5
//!
//! [params]                        # uniform = [lo, hi] | normal = {..} | choice = [..] | fixed = x
//! mass_factor = { uniform = [0.7, 1.3] }
//! inertia_x_factor = { uniform = [0.7, 1.3] }
//! pulse_x_force_n = { choice = [-2.0, 2.0] }
//! pulse_x_start_s = { uniform = [15.0, 140.0] }
//! delay_steps = { uniform = [0, 50] }
//! gamma = { normal = { mean = 2.0, sd = 0.3, min = 1.5, max = 3.0 } }
//! ```

use super::dist::Dist;
use super::params::{self, PulsesOn, Values, PARAMS};
use super::rng;
use crate::config::{ConfigError, HinfConfig, RunConfig};
use crate::mission::{ControllerKind, RunSpec};
use control::Geometry;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The most samples one campaign may ask for; 1e9 flights is years of CPU here.
pub const MAX_SAMPLES: u64 = 1_000_000_000;
/// The most controllers compared side by side.
pub const MAX_CONTROLLERS: usize = 8;
/// The longest campaign file accepted (the web API and workers take it as text).
pub const MAX_TEXT_BYTES: usize = 64 * 1024;

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignConfig {
    pub samples: Option<u64>,
    pub seed: Option<u64>,
    pub controllers: Option<Vec<String>>,
    /// `all` or `leader`: who the force pulses hit.
    pub pulses_on: Option<String>,
    /// The follower geometry instead of the scenario's.
    pub geometry: Option<GeometryConfig>,
    /// The base mission, as a run configuration (its `controller`, `vehicle_controllers`,
    /// `circumstance` and `log_hz` are the campaign's business and refused here).
    #[serde(default)]
    pub mission: RunConfig,
    pub success: Option<SuccessConfig>,
    #[serde(default)]
    pub params: BTreeMap<String, Dist>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeometryConfig {
    pub d_m: f64,
    pub rho_rad: f64,
    pub sigma_rad: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuccessConfig {
    pub formation_rmse_after_m: Option<f64>,
    pub min_separation_m: Option<f64>,
}

/// The success bound when none is given: the issue's "within 5 cm".
pub const DEFAULT_RMSE_BOUND_M: f64 = 0.05;

#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    #[error("campaign file: {0}")]
    Parse(String),
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
    #[error("mission: {0}")]
    Mission(#[from] ConfigError),
    #[error("sample {sample}, {controller}: {source}")]
    Sample { sample: u64, controller: ControllerKind, source: ConfigError },
}

fn invalid(field: impl Into<String>, reason: impl Into<String>) -> CampaignError {
    CampaignError::Invalid { field: field.into(), reason: reason.into() }
}

/// A validated campaign: every distribution inside its parameter's range, the base mission
/// resolvable for every controller.
#[derive(Debug, Clone, PartialEq)]
pub struct Campaign {
    pub samples: u64,
    pub seed: u64,
    pub controllers: Vec<ControllerKind>,
    /// Sampled parameters in [`PARAMS`] order: (index into PARAMS, distribution).
    pub params: Vec<(usize, Dist)>,
    pub rmse_bound_m: f64,
    pub min_separation_m: Option<f64>,
    pulses_on: PulsesOn,
    geometry: Option<Geometry>,
    base: RunConfig,
    /// The configuration this campaign was validated from, so workers can rebuild it.
    pub config: CampaignConfig,
}

impl CampaignConfig {
    pub fn from_toml(text: &str) -> Result<Self, CampaignError> {
        if text.len() > MAX_TEXT_BYTES {
            return Err(CampaignError::Parse(format!("longer than {MAX_TEXT_BYTES} bytes")));
        }
        toml::from_str(text).map_err(|e| CampaignError::Parse(e.to_string()))
    }

    /// The configuration as TOML, the form workers receive it in (floats round-trip exactly).
    pub fn to_toml(&self) -> Result<String, CampaignError> {
        toml::to_string(self).map_err(|e| CampaignError::Parse(e.to_string()))
    }

    pub fn validate(&self) -> Result<Campaign, CampaignError> {
        let samples = self.samples.unwrap_or(1000);
        if !(1..=MAX_SAMPLES).contains(&samples) {
            return Err(invalid("samples", format!("must be between 1 and {MAX_SAMPLES}, got {samples}")));
        }
        let seed = self.seed.unwrap_or(1);
        if seed > i64::MAX as u64 {
            // TOML integers are i64, and workers receive the campaign as TOML.
            return Err(invalid("seed", format!("must be at most {}, got {seed}", i64::MAX)));
        }
        let names = self.controllers.clone().unwrap_or_else(|| vec!["hinf".into(), "ibs".into()]);
        if names.is_empty() || names.len() > MAX_CONTROLLERS {
            return Err(invalid(
                "controllers",
                format!("needs 1 to {MAX_CONTROLLERS} names, got {}", names.len()),
            ));
        }
        let controllers: Vec<ControllerKind> = names
            .iter()
            .map(|n| n.parse().map_err(|e: String| invalid("controllers", e)))
            .collect::<Result<_, _>>()?;
        if (1..controllers.len()).any(|i| controllers[..i].contains(&controllers[i])) {
            return Err(invalid("controllers", "lists a controller twice"));
        }
        let m = &self.mission;
        for (field, set) in [
            ("controller", m.controller.is_some()),
            ("vehicle_controllers", m.vehicle_controllers.is_some()),
            ("circumstance", m.circumstance.is_some()),
            ("log_hz", m.log_hz.is_some()),
        ] {
            if set {
                return Err(invalid(
                    format!("mission.{field}"),
                    "is not a campaign setting (controllers are listed at the top, the world is sampled)",
                ));
            }
        }
        let pulses_on = match self.pulses_on.as_deref().unwrap_or("all") {
            "all" => PulsesOn::All,
            "leader" => PulsesOn::Leader,
            other => return Err(invalid("pulses_on", format!("expected all or leader, got {other:?}"))),
        };
        let geometry =
            self.geometry.map(|g| Geometry { d_m: g.d_m, rho_rad: g.rho_rad, sigma_rad: g.sigma_rad });
        if let Some(g) = &geometry {
            if !(g.d_m.is_finite()
                && g.d_m > 0.0
                && g.d_m <= 100.0
                && g.rho_rad.is_finite()
                && g.sigma_rad.is_finite())
            {
                return Err(invalid(
                    "geometry",
                    format!("needs 0 < d_m <= 100 and finite angles, got {g:?}"),
                ));
            }
        }
        let base = m.clone();
        let (probe, _) = base.resolve()?;
        let mut params = Vec::new();
        for (name, dist) in &self.params {
            let Some(i) = params::index(name) else {
                let known: Vec<&str> = PARAMS.iter().map(|p| p.name).collect();
                return Err(invalid(
                    format!("params.{name}"),
                    format!("unknown parameter (expected one of {})", known.join(", ")),
                ));
            };
            dist.check().map_err(|e| invalid(format!("params.{name}"), e))?;
            let info = &PARAMS[i];
            let max = if name.starts_with("pulse_") && name.ends_with("_start_s") {
                probe.duration_s
            } else {
                info.max
            };
            let (lo, hi) = dist.bounds();
            if lo < info.min || hi > max {
                return Err(invalid(
                    format!("params.{name}"),
                    format!(
                        "draws in [{lo}, {hi}], outside the allowed [{}, {max}] ({})",
                        info.min, info.doc
                    ),
                ));
            }
            params.push((i, dist.clone()));
        }
        params.sort_by_key(|(i, _)| *i);
        let success = self.success.unwrap_or_default();
        let rmse_bound_m = success.formation_rmse_after_m.unwrap_or(DEFAULT_RMSE_BOUND_M);
        if !(rmse_bound_m.is_finite() && rmse_bound_m > 0.0) {
            return Err(invalid(
                "success.formation_rmse_after_m",
                format!("must be > 0, got {rmse_bound_m}"),
            ));
        }
        if let Some(s) = success.min_separation_m.filter(|s| !(s.is_finite() && *s >= 0.0)) {
            return Err(invalid("success.min_separation_m", format!("must be >= 0, got {s}")));
        }
        let campaign = Campaign {
            samples,
            seed,
            controllers,
            params,
            rmse_bound_m,
            min_separation_m: success.min_separation_m,
            pulses_on,
            geometry,
            base,
            config: self.clone(),
        };
        campaign.check_extremes()?;
        Ok(campaign)
    }
}

impl Campaign {
    /// Column names of the sampled parameters, in the order [`Campaign::values`] returns them.
    pub fn param_names(&self) -> Vec<&'static str> {
        self.params.iter().map(|(i, _)| PARAMS[*i].name).collect()
    }

    /// The drawn values of sample `i`, in [`Campaign::param_names`] order.
    pub fn values(&self, sample: u64) -> Vec<f64> {
        self.params
            .iter()
            .map(|(i, d)| {
                let x = d.draw(self.seed, sample, rng::key(PARAMS[*i].name));
                if PARAMS[*i].integer {
                    x.round()
                } else {
                    x
                }
            })
            .collect()
    }

    /// One run per controller of sample `i`, all in the same world.
    pub fn sample(&self, sample: u64) -> Result<Vec<RunSpec>, CampaignError> {
        self.specs_for(&self.values(sample), sample)
    }

    fn specs_for(&self, drawn: &[f64], sample: u64) -> Result<Vec<RunSpec>, CampaignError> {
        let mut values = Values([None; PARAMS.len()]);
        for ((i, _), x) in self.params.iter().zip(drawn) {
            values.0[*i] = Some(*x);
        }
        let mut cfg = self.base.clone();
        cfg.delay_steps = values.get("delay_steps").map(|x| x as u64).or(cfg.delay_steps);
        cfg.exchange_every_steps =
            values.get("exchange_every_steps").map(|x| x as u64).or(cfg.exchange_every_steps);
        let weights = ["gamma", "w1", "w2", "w3", "w4"].map(|n| values.get(n));
        if weights.iter().any(Option::is_some) {
            let h = cfg.hinf.get_or_insert_with(HinfConfig::default);
            let all = crate::config::Axes::All;
            h.gamma = weights[0].or(h.gamma);
            for (slot, w) in [&mut h.w1, &mut h.w2, &mut h.w3, &mut h.w4].into_iter().zip(&weights[1..]) {
                *slot = w.map(all).or(*slot);
            }
        }
        let gusts = rng::bits(self.seed, sample, rng::key("gusts"), 0);
        self.controllers
            .iter()
            .map(|&controller| {
                let run = RunConfig { controller: Some(controller.to_string()), ..cfg.clone() };
                let (mut spec, _) =
                    run.resolve().map_err(|source| CampaignError::Sample { sample, controller, source })?;
                if let Some(g) = self.geometry {
                    spec.scenario.geometry = g;
                }
                let vehicles = spec.followers() + 1;
                spec.world = Some(values.world(
                    &spec.params,
                    vehicles,
                    spec.scenario.pulse_times_s,
                    self.pulses_on,
                    gusts,
                ));
                // A campaign reports no L2 gain (`eval::FlightMetrics`): the undisturbed twin
                // would fly for nothing.
                spec.l2_gain = false;
                Ok(spec)
            })
            .collect()
    }

    /// Resolves the runs at every distribution's lower and upper bound (the others at their
    /// lower), so a gain design that fails at an edge is refused before the campaign starts.
    fn check_extremes(&self) -> Result<(), CampaignError> {
        for pick in [0usize, 1] {
            let drawn: Vec<f64> = self
                .params
                .iter()
                .map(|(_, d)| {
                    let (lo, hi) = d.bounds();
                    if pick == 0 {
                        lo
                    } else {
                        hi
                    }
                })
                .collect();
            self.specs_for(&drawn, u64::MAX).map_err(|e| match e {
                CampaignError::Sample { controller, source, .. } => invalid(
                    "params",
                    format!(
                        "at every distribution's {} bound, {controller}: {source}",
                        ["lower", "upper"][pick]
                    ),
                ),
                other => other,
            })?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn documented_example() -> String {
        include_str!("config.rs")
            .lines()
            .skip_while(|l| !l.starts_with("//! ```toml"))
            .skip(1)
            .take_while(|l| !l.starts_with("//! ```"))
            .map(|l| l.trim_start_matches("//!").trim_start())
            .collect::<Vec<_>>()
            .join("\n")
    }

    #[test]
    fn documented_example_and_shipped_file_validate() {
        for text in [documented_example(), include_str!("../../../campaign.toml").to_string()] {
            let c = CampaignConfig::from_toml(&text).expect("parses").validate().expect("valid");
            assert_eq!(c.controllers[..2], [ControllerKind::Hinf, ControllerKind::Ibs]);
            let runs = c.sample(0).expect("sample 0");
            assert_eq!(runs.len(), c.controllers.len());
            assert_eq!(runs[0].world, runs[1].world, "both controllers fly one world");
            assert_eq!(runs[1].controllers[0], ControllerKind::Ibs);
        }
    }

    #[test]
    fn samples_are_reproducible_and_differ() {
        let c = CampaignConfig::from_toml(&documented_example()).expect("parses").validate().expect("valid");
        assert_eq!(c.values(17), c.values(17));
        assert_ne!(c.values(17), c.values(18));
        let again = CampaignConfig::from_toml(&c.config.to_toml().expect("toml")).expect("parses");
        assert_eq!(again.validate().expect("valid").values(17), c.values(17), "the TOML workers get");
        let delay = c.param_names().iter().position(|n| *n == "delay_steps").expect("sampled");
        assert!((0..200).all(|i| c.values(i)[delay].fract() == 0.0), "integers are rounded");
    }

    #[test]
    fn bad_campaigns_say_what_is_wrong() {
        let bad = |text: &str| match CampaignConfig::from_toml(text) {
            Ok(c) => c.validate().expect_err("invalid").to_string(),
            Err(e) => e.to_string(),
        };
        assert!(bad("sampels = 3").contains("sampels"));
        assert!(bad("samples = 0").contains("samples"));
        assert!(bad("controllers = [\"pid\"]").contains("pid"));
        assert!(bad("controllers = [\"hinf\", \"hinf\"]").contains("twice"));
        assert!(bad("[params]\nmass = { uniform = [1, 2] }").contains("unknown parameter"));
        assert!(
            bad("[params]\nmass_factor = { uniform = [0.1, 2] }").contains("outside the allowed [0.2, 5]")
        );
        assert!(bad("[params]\nmass_factor = { uniform = [2, 1] }").contains("lo <= hi"));
        assert!(bad("[params]\nmass_factor = { triangle = [1, 2] }").contains("triangle"));
        assert!(bad("[params]\npulse_x_start_s = { uniform = [0, 500] }").contains("500"));
        assert!(bad("[params]\ngamma = { uniform = [1.0, 2.0] }").contains("lower bound"));
        assert!(bad("pulses_on = \"some\"").contains("pulses_on"));
        assert!(bad("[mission]\ncontroller = \"ibs\"").contains("mission.controller"));
        assert!(bad("[mission]\nscenario = \"path9\"").contains("path9"));
        assert!(bad("[success]\nformation_rmse_after_m = 0").contains("formation_rmse_after_m"));
    }
}
