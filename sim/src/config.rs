//! Run configuration: a TOML file (`deny_unknown_fields`), overridden field by field by
//! command-line flags, then validated into a [`RunSpec`]. Nothing runs, and nothing is
//! written, until validation has passed.
//!
//! ```toml
//! scenario = "path2"            # path1 | path2 | square | helix | eight
//! circumstance = "disturbed"    # nominal | disturbed | plus30 | minus30 | leader-only | mass20
//! controller = "hinf"           # hinf | ibs | hinf-i | ibs-unprotected, for every vehicle ...
//! vehicle_controllers = ["hinf", "ibs"]  # ... or one per vehicle, leader first
//! followers = 1
//! duration_s = 120.0
//! dt_s = 0.001
//! delay_steps = 0               # leader -> follower communication delay
//! exchange_every_steps = 1      # leader publishes every N steps (sample-and-hold)
//! log_hz = 100.0
//! wind = { constant = { force_n = [0.2, 0.0, 0.0] } }  # N, world frame, on every vehicle; or
//!                               # { gust = { mean_n = [..], amplitude_n = [..], omega_rad_s = 1.0 } }
//!
//! [hinf]
//! gamma = 2.0
//! w1 = 12.0                     # a number for every axis, or [x, y, z]
//! w2 = 3.0
//! w3 = 4.0
//! w4 = 0.01
//! # gains = { k_p = 4.0, k_v = 4.0, k_zeta = 2.0, k_eta = [0.2, 0.2, 0.25] }  # checked by Theorem 2
//!
//! [ibs]
//! b = 2.0
//! c = 2.0
//! k = 1.0
//!
//! [hinf_i]                      # gamma and W1..W4 are [hinf]'s; the tracking loop is designed
//! observer_rad_s = 20.0         # for sqrt(gamma^2 - 1), so hinf-i needs gamma > sqrt 2 (D1)
//!
//! [gusts]                       # smooth random force on every vehicle (MODEL.md section 7)
//! amplitude_n = [0.3, 0.3, 0.1] # N per world axis, at most MAX_WIND_N
//! period_s = 0.5                # a new random knot every period_s, in [dt_s, MAX_GUST_PERIOD_S]
//! seed = 7
//! ```

use crate::mission::{ControllerKind, RunSpec};
use crate::scenario::{Circumstance, Scenario, ScenarioError};
use control::{GainError, HinfGains, IbsGains};
use nalgebra::Vector3;
use plant::{Gusts, Wind};
use serde::{Deserialize, Serialize};

/// One number for every axis, or one per axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Axes {
    All(f64),
    Each([f64; 3]),
}

impl Axes {
    pub fn vector(self) -> Vector3<f64> {
        match self {
            Axes::All(x) => Vector3::repeat(x),
            Axes::Each(v) => Vector3::from(v),
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HinfGainsConfig {
    pub k_p: Axes,
    pub k_v: Axes,
    pub k_zeta: Axes,
    pub k_eta: Axes,
}

impl Default for Axes {
    fn default() -> Self {
        Axes::All(0.0)
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HinfConfig {
    pub gamma: Option<f64>,
    pub w1: Option<Axes>,
    pub w2: Option<Axes>,
    pub w3: Option<Axes>,
    pub w4: Option<Axes>,
    pub gains: Option<HinfGainsConfig>,
}

/// hinf-i's own input; its gamma and weights are those of [`HinfConfig`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HinfIConfig {
    /// Disturbance-observer bandwidth L (rad/s), > 0 and at most [`MAX_OBSERVER_RAD_S`].
    pub observer_rad_s: Option<Axes>,
}

/// Beyond this the observer only follows the attitude loop's transients (about 20 rad/s).
pub const MAX_OBSERVER_RAD_S: f64 = 1000.0;

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IbsConfig {
    pub b: Option<Axes>,
    pub c: Option<Axes>,
    pub k: Option<Axes>,
}

/// The raw configuration; every field optional so a file and flags can be layered.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub scenario: Option<String>,
    pub circumstance: Option<String>,
    pub controller: Option<String>,
    pub vehicle_controllers: Option<Vec<String>>,
    pub followers: Option<usize>,
    pub duration_s: Option<f64>,
    pub dt_s: Option<f64>,
    pub delay_steps: Option<u64>,
    pub exchange_every_steps: Option<u64>,
    pub log_hz: Option<f64>,
    pub hinf: Option<HinfConfig>,
    pub ibs: Option<IbsConfig>,
    pub hinf_i: Option<HinfIConfig>,
    pub wind: Option<Wind>,
    pub gusts: Option<Gusts>,
}

/// Largest wind or gust force per axis [N]: four times the nominal vehicle's weight, about
/// its largest thrust (4 m^ g), beyond which no controller can hold a position.
pub const MAX_WIND_N: f64 = 20.0;
/// Largest wind-gust angular frequency [rad/s] (the attitude loop's bandwidth is ~20 rad/s).
pub const MAX_WIND_OMEGA_RAD_S: f64 = 1000.0;
/// Longest time between gust knots [s].
pub const MAX_GUST_PERIOD_S: f64 = 3600.0;

fn check_forces(field: &'static str, f: &[f64; 3]) -> Result<(), ConfigError> {
    match f.iter().find(|x| !(x.is_finite() && x.abs() <= MAX_WIND_N)) {
        Some(x) => {
            Err(invalid(field, format!("every axis must be finite and within +-{MAX_WIND_N} N, got {x}")))
        }
        None => Ok(()),
    }
}

fn check_wind(wind: &Wind) -> Result<(), ConfigError> {
    match wind {
        Wind::Constant { force_n } => check_forces("wind.force_n", force_n),
        Wind::Gust { mean_n, amplitude_n, omega_rad_s } => {
            check_forces("wind.mean_n", mean_n)?;
            check_forces("wind.amplitude_n", amplitude_n)?;
            if !(omega_rad_s.is_finite() && (0.0..=MAX_WIND_OMEGA_RAD_S).contains(omega_rad_s)) {
                return Err(invalid(
                    "wind.omega_rad_s",
                    format!("must be in [0, {MAX_WIND_OMEGA_RAD_S}] rad/s, got {omega_rad_s}"),
                ));
            }
            Ok(())
        }
    }
}

fn check_gusts(g: &Gusts, dt_s: f64) -> Result<(), ConfigError> {
    check_forces("gusts.amplitude_n", &g.amplitude_n)?;
    if let Some(a) = g.amplitude_n.iter().find(|a| **a < 0.0) {
        return Err(invalid("gusts.amplitude_n", format!("must be >= 0 N, got {a}")));
    }
    if !(g.period_s.is_finite() && g.period_s >= dt_s && g.period_s <= MAX_GUST_PERIOD_S) {
        return Err(invalid(
            "gusts.period_s",
            format!("must be in [dt_s = {dt_s}, {MAX_GUST_PERIOD_S}] s, got {}", g.period_s),
        ));
    }
    Ok(())
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("configuration file: {0}")]
    Parse(String),
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error("H-infinity gains: {0}")]
    Gains(#[from] GainError),
    #[error("IBS gains: {0}")]
    IbsGains(GainError),
    #[error("hinf-i gains: {0}")]
    HinfIGains(GainError),
    #[error("{field}: {reason}")]
    Invalid { field: &'static str, reason: String },
}

fn invalid(field: &'static str, reason: impl Into<String>) -> ConfigError {
    ConfigError::Invalid { field, reason: reason.into() }
}

/// Output options that do not change the flight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputOptions {
    pub log_hz: f64,
}

pub const MAX_FOLLOWERS: usize = 256;

impl RunConfig {
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))
    }

    /// `self` with every field that `over` sets replaced by `over`'s value.
    #[must_use]
    pub fn overridden_by(self, over: RunConfig) -> Self {
        let hinf = match (self.hinf, over.hinf) {
            (Some(a), Some(b)) => Some(HinfConfig {
                gamma: b.gamma.or(a.gamma),
                w1: b.w1.or(a.w1),
                w2: b.w2.or(a.w2),
                w3: b.w3.or(a.w3),
                w4: b.w4.or(a.w4),
                gains: b.gains.or(a.gains),
            }),
            (a, b) => b.or(a),
        };
        let ibs = match (self.ibs, over.ibs) {
            (Some(a), Some(b)) => Some(IbsConfig { b: b.b.or(a.b), c: b.c.or(a.c), k: b.k.or(a.k) }),
            (a, b) => b.or(a),
        };
        Self {
            scenario: over.scenario.or(self.scenario),
            circumstance: over.circumstance.or(self.circumstance),
            controller: over.controller.or(self.controller),
            vehicle_controllers: over.vehicle_controllers.or(self.vehicle_controllers),
            followers: over.followers.or(self.followers),
            duration_s: over.duration_s.or(self.duration_s),
            dt_s: over.dt_s.or(self.dt_s),
            delay_steps: over.delay_steps.or(self.delay_steps),
            exchange_every_steps: over.exchange_every_steps.or(self.exchange_every_steps),
            log_hz: over.log_hz.or(self.log_hz),
            hinf,
            ibs,
            hinf_i: over.hinf_i.or(self.hinf_i),
            wind: over.wind.or(self.wind),
            gusts: over.gusts.or(self.gusts),
        }
    }

    /// Validates everything and builds the run.
    pub fn resolve(&self) -> Result<(RunSpec, OutputOptions), ConfigError> {
        let scenario = Scenario::named(self.scenario.as_deref().unwrap_or("path1"))?;
        let circumstance: Circumstance = self.circumstance.as_deref().unwrap_or("nominal").parse()?;
        let followers = self.followers.unwrap_or(1);
        if !(1..=MAX_FOLLOWERS).contains(&followers) {
            return Err(invalid(
                "followers",
                format!("must be between 1 and {MAX_FOLLOWERS}, got {followers}"),
            ));
        }
        let parse_kind = |s: &str| s.parse::<ControllerKind>().map_err(|e| invalid("controller", e));
        let controllers = match &self.vehicle_controllers {
            Some(list) => {
                if list.len() != followers + 1 {
                    return Err(invalid(
                        "vehicle_controllers",
                        format!("needs {} entries (leader first), got {}", followers + 1, list.len()),
                    ));
                }
                list.iter().map(|s| parse_kind(s)).collect::<Result<Vec<_>, _>>()?
            }
            None => vec![parse_kind(self.controller.as_deref().unwrap_or("hinf"))?; followers + 1],
        };
        let mut spec = RunSpec::new(scenario, circumstance, controllers[0], followers)?;
        spec.controllers = controllers;
        let positive = |field: &'static str, x: f64| {
            if x.is_finite() && x > 0.0 {
                Ok(x)
            } else {
                Err(invalid(field, format!("must be a finite number > 0, got {x}")))
            }
        };
        if let Some(d) = self.duration_s {
            spec.duration_s = positive("duration_s", d)?;
        }
        if let Some(dt) = self.dt_s {
            spec.dt_s = positive("dt_s", dt)?;
            if dt > 0.02 {
                return Err(invalid(
                    "dt_s",
                    format!("must be at most 0.02 s for a stable attitude loop, got {dt}"),
                ));
            }
        }
        if spec.steps() == 0 {
            return Err(invalid("duration_s", "is shorter than one step"));
        }
        spec.delay_steps = self.delay_steps.unwrap_or(0);
        if spec.delay_steps > 100_000 {
            return Err(invalid("delay_steps", format!("must be at most 100000, got {}", spec.delay_steps)));
        }
        spec.exchange_every_steps = self.exchange_every_steps.unwrap_or(1);
        if spec.exchange_every_steps == 0 {
            return Err(invalid("exchange_every_steps", "must be at least 1"));
        }
        let log_hz = positive("log_hz", self.log_hz.unwrap_or(100.0))?;
        if let Some(w) = &self.wind {
            check_wind(w)?;
            spec.wind = Some(w.clone());
        }
        if let Some(g) = &self.gusts {
            check_gusts(g, spec.dt_s)?;
            spec.gusts = Some(*g);
        }
        if let Some(h) = &self.hinf {
            let d = &mut spec.hinf_design;
            d.gamma = h.gamma.unwrap_or(d.gamma);
            for (slot, value) in [(&mut d.w1, h.w1), (&mut d.w2, h.w2), (&mut d.w3, h.w3), (&mut d.w4, h.w4)]
            {
                if let Some(v) = value {
                    *slot = v.vector();
                }
            }
            spec.hinf_gains = match &h.gains {
                Some(g) => {
                    let gains = HinfGains {
                        k_p: g.k_p.vector(),
                        k_v: g.k_v.vector(),
                        k_zeta: g.k_zeta.vector(),
                        k_eta: g.k_eta.vector(),
                    };
                    spec.hinf_design.check(&gains, &spec.params.inertia_kg_m2)?;
                    gains
                }
                None => spec.hinf_design.design(&spec.params.inertia_kg_m2)?,
            };
        }
        if let Some(i) = &self.ibs {
            let d = IbsGains::default();
            spec.ibs_gains = IbsGains {
                b: i.b.map_or(d.b, Axes::vector),
                c: i.c.map_or(d.c, Axes::vector),
                k: i.k.map_or(d.k, Axes::vector),
            };
            spec.ibs_gains.validate().map_err(ConfigError::IbsGains)?;
        }
        if let Some(l) = self.hinf_i.as_ref().and_then(|h| h.observer_rad_s) {
            let l = l.vector();
            if l.max() > MAX_OBSERVER_RAD_S {
                return Err(invalid(
                    "observer_rad_s",
                    format!("must be at most {MAX_OBSERVER_RAD_S}, got {}", l.max()),
                ));
            }
            spec.hinf_i_design.observer_rad_s = l;
        }
        // Designed only when flown: a gamma in (1, sqrt 2] is valid for H-infinity alone.
        spec.hinf_i_design.hinf = spec.hinf_design;
        if spec.controllers.contains(&ControllerKind::HinfI) {
            spec.hinf_i_gains =
                spec.hinf_i_design.design(&spec.params.inertia_kg_m2).map_err(ConfigError::HinfIGains)?;
        }
        Ok((spec, OutputOptions { log_hz }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn documented_example_parses_and_resolves() {
        let doc = include_str!("config.rs");
        let example: String = doc
            .lines()
            .skip_while(|l| !l.starts_with("//! ```toml"))
            .skip(1)
            .take_while(|l| !l.starts_with("//! ```"))
            .map(|l| l.trim_start_matches("//!").trim_start())
            .collect::<Vec<_>>()
            .join("\n");
        let cfg = RunConfig::from_toml(&example).expect("documented example parses");
        let (spec, out) = cfg.resolve().expect("documented example is valid");
        assert_eq!(spec.scenario.name, "path2");
        assert_eq!(spec.controllers, vec![ControllerKind::Hinf, ControllerKind::Ibs]);
        assert_eq!(out.log_hz, 100.0);
        assert_eq!(spec.wind, Some(Wind::Constant { force_n: [0.2, 0.0, 0.0] }));
        assert_eq!(spec.gusts, Some(Gusts { amplitude_n: [0.3, 0.3, 0.1], period_s: 0.5, seed: 7 }));
        assert!(spec.has_disturbance_signal(), "wind makes the undisturbed twin run");
    }

    #[test]
    fn wind_and_gusts_are_bounded_and_reach_every_vehicle() {
        let bad = |toml: &str| {
            RunConfig::from_toml(toml).expect("parses").resolve().expect_err("invalid").to_string()
        };
        assert!(bad("wind = { constant = { force_n = [25.0, 0.0, 0.0] } }").starts_with("wind.force_n"));
        assert!(bad("wind = { gust = { mean_n = [0, 0, 0], amplitude_n = [1, 0, 0], omega_rad_s = -1.0 } }")
            .starts_with("wind.omega_rad_s"));
        assert!(bad("[gusts]\namplitude_n = [-1, 0, 0]\nperiod_s = 1.0\nseed = 1")
            .starts_with("gusts.amplitude_n"));
        assert!(
            bad("[gusts]\namplitude_n = [1, 0, 0]\nperiod_s = 1e-5\nseed = 1").starts_with("gusts.period_s")
        );
        let (spec, _) = RunConfig::from_toml(
            "followers = 2\nwind = \
                { constant = { force_n = [0.1, 0.0, 0.0] } }\n[gusts]\namplitude_n = [0.2, 0.2, \
                0.0]\nperiod_s = 1.0\nseed = 3",
        )
        .expect("parses")
        .resolve()
        .expect("valid");
        let agents = spec.agents(true);
        assert_eq!(agents.len(), 3);
        let seeds: Vec<u64> = agents.iter().map(|a| a.disturbance.gusts.expect("gusts").seed).collect();
        assert!(seeds[0] != seeds[1] && seeds[1] != seeds[2], "{seeds:?}");
        assert!(agents.iter().all(|a| a.disturbance.wind == spec.wind));
        assert!(spec.agents(false).iter().all(|a| a.disturbance.is_none()), "the twin is undisturbed");
        let (plain, _) = RunConfig::default().resolve().expect("valid");
        assert!(!plain.has_disturbance_signal() && plain.wind.is_none() && plain.gusts.is_none());
    }

    #[test]
    fn unknown_fields_and_names_are_errors() {
        let err = RunConfig::from_toml("scenaro = \"path1\"").expect_err("typo");
        assert!(err.to_string().contains("scenaro"), "{err}");
        let bad = |toml: &str| {
            RunConfig::from_toml(toml).expect("parses").resolve().expect_err("invalid").to_string()
        };
        assert!(bad("scenario = \"path9\"").contains("path9"));
        assert!(bad("circumstance = \"windy\"").contains("windy"));
        assert!(bad("controller = \"pid\"").contains("pid"));
        assert!(bad("dt_s = -1.0").contains("dt_s"));
        assert!(bad("[hinf]\ngamma = 1.0").contains("gamma"));
        assert!(bad("[hinf]\nw3 = [4.0, 0.0, 4.0]").contains("W3 on y"));
        assert!(bad("[ibs]\nc = -2.0").contains("c on x"));
        let weak =
            "[hinf]\ngains = { k_p = 4.0, k_v = [4.0, 3.1, 4.0], k_zeta = 2.0, k_eta = [0.2, 0.2, 0.25] }";
        assert_eq!(bad(weak), "H-infinity gains: K_v on y: 3.1 < 4 required by (17)");
        assert!(bad("controller = \"hinf-i\"\n[hinf]\ngamma = 1.3").starts_with("hinf-i gains: (D1)"));
        assert!(bad("controller = \"hinf-i\"\n[hinf_i]\nobserver_rad_s = [10, 0, 10]").contains("(D2)"));
        assert!(bad("[hinf_i]\nobserver_rad_s = 1e6").contains("observer_rad_s"));
    }

    #[test]
    fn hinf_i_follows_the_hinf_design_and_its_own_observer() {
        let cfg = RunConfig::from_toml(
            "controller = \"hinf-i\"\n[hinf]\ngamma = 3.0\n[hinf_i]\nobserver_rad_s = 20.0",
        )
        .expect("parses");
        let (spec, _) = cfg.resolve().expect("valid");
        assert_eq!(spec.controllers[0], ControllerKind::HinfI);
        assert_eq!(spec.hinf_i_design.hinf.gamma, 3.0);
        assert_eq!(spec.hinf_i_gains.observer_rad_s, Vector3::repeat(20.0));
        // gamma_T = sqrt 8: a = 8/7, K_p = sqrt(8/7 * 12).
        approx::assert_relative_eq!(
            spec.hinf_i_gains.hinf.k_p[0],
            (8.0f64 / 7.0 * 12.0).sqrt(),
            epsilon = 1e-12
        );
        // H-infinity alone may take a gamma hinf-i refuses.
        let (spec, _) =
            RunConfig::from_toml("[hinf]\ngamma = 1.3").expect("parses").resolve().expect("valid");
        assert_eq!(spec.hinf_design.gamma, 1.3);
    }

    #[test]
    fn flags_override_the_file() {
        let file =
            RunConfig::from_toml("scenario = \"path2\"\nfollowers = 3\n[hinf]\ngamma = 3.0").expect("parses");
        let flags = RunConfig {
            scenario: Some("path1".into()),
            hinf: Some(HinfConfig { w1: Some(Axes::All(20.0)), ..Default::default() }),
            ..Default::default()
        };
        let merged = file.overridden_by(flags);
        let (spec, _) = merged.resolve().expect("valid");
        assert_eq!(spec.scenario.name, "path1");
        assert_eq!(spec.followers(), 3);
        assert_eq!(spec.hinf_design.gamma, 3.0);
        assert_eq!(spec.hinf_design.w1, Vector3::repeat(20.0));
    }
}
