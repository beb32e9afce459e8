//! The OpenAPI schema of `POST /api/campaigns`'s body: `sim::campaign::CampaignConfig` (the
//! campaign file as JSON) with the bounds `sim` checks and the web's own
//! ([`crate::campaigns::MAX_SAMPLES`]), from the same constants. `sim` has no `ToSchema`, so
//! the schema is written here and put in place of the `CampaignBody` placeholder by
//! [`super::schema::annotate`].
//!
//! What a schema cannot state stays a documented 422: a pulse onset beyond the mission's
//! duration, gains that fail at a distribution's bound, more than
//! [`crate::campaigns::MAX_AGENT_STEPS`] of work.

use serde_json::{json, Value};
use sim::campaign::config::MAX_CONTROLLERS;
use sim::campaign::dist::MAX_CHOICES;
use sim::campaign::params::PARAMS;
use sim::config::{MAX_FOLLOWERS, MAX_GUST_PERIOD_S, MAX_OBSERVER_RAD_S, MAX_WIND_N, MAX_WIND_OMEGA_RAD_S};
use sim::mission::CONTROLLERS;
use sim::scenario::SCENARIOS;

use crate::campaigns::MAX_SAMPLES;

/// `null` allowed too: every optional field may be given as `null`.
fn or_null(schema: Value) -> Value {
    json!({ "oneOf": [{ "type": "null" }, schema] })
}

fn object(properties: Value) -> Value {
    json!({ "type": "object", "additionalProperties": false, "properties": properties })
}

/// One number for every axis or `[x, y, z]`, each > 0 and at most `max`; optional (`null`).
fn axes(max: Option<f64>) -> Value {
    or_null(required_axes(max))
}

/// [`axes`] where the field must be given (the explicit gains: `sim::config::HinfGainsConfig`).
fn required_axes(max: Option<f64>) -> Value {
    let mut one = json!({ "type": "number", "exclusiveMinimum": 0.0 });
    if let Some(max) = max {
        one["maximum"] = json!(max);
    }
    json!({ "oneOf": [one.clone(), { "type": "array", "items": one, "minItems": 3, "maxItems": 3 }] })
}

/// Three forces [N], each within +-`MAX_WIND_N`.
fn forces(min: f64) -> Value {
    let n = json!({ "type": "number", "minimum": min, "maximum": MAX_WIND_N });
    json!({ "type": "array", "items": n, "minItems": 3, "maxItems": 3 })
}

/// How one parameter is drawn, every value inside `[min, max]`.
fn dist(min: f64, max: f64, doc: &str) -> Value {
    let x = json!({ "type": "number", "minimum": min, "maximum": max });
    let one = |name: &str, schema: Value| {
        json!({
            "type": "object", "additionalProperties": false, "required": [name], "properties": { name: schema },
        })
    };
    json!({
        "description": doc,
        "oneOf": [
            one("uniform", json!({
                "type": "array", "items": x, "minItems": 2, "maxItems": 2, "description": "[lo, hi], lo <= hi",
            })),
            one("normal", json!({
                "type": "object", "additionalProperties": false, "required": ["mean", "sd", "min", "max"],
                "description": "A normal truncated to [min, max] by rejection; min <= mean <= max",
                "properties": { "mean": x, "sd": { "type": "number", "exclusiveMinimum": 0.0 }, "min": x, "max": x },
            })),
            one("choice", json!({ "type": "array", "items": x, "minItems": 1, "maxItems": MAX_CHOICES })),
            one("fixed", x),
        ],
    })
}

fn params() -> Value {
    let mut props = serde_json::Map::new();
    for p in &PARAMS {
        let doc = if p.name.starts_with("pulse_") && p.name.ends_with("_start_s") {
            format!("{} (at most the mission's duration_s)", p.doc)
        } else {
            p.doc.to_string()
        };
        props.insert(p.name.to_string(), dist(p.min, p.max, &doc));
    }
    let mut schema = object(Value::Object(props));
    schema["description"] =
        json!("The sampled parameters: a distribution each, inside the parameter's range");
    schema
}

fn mission() -> Value {
    let mut schema = object(json!({
        "scenario": or_null(json!({ "enum": SCENARIOS })),
        "followers": or_null(json!({ "type": "integer", "minimum": 1, "maximum": MAX_FOLLOWERS })),
        "duration_s": or_null(json!({ "type": "number", "exclusiveMinimum": 0.0, "description": "At least one step" })),
        "dt_s": or_null(json!({ "type": "number", "exclusiveMinimum": 0.0, "maximum": 0.02 })),
        "delay_steps": or_null(json!({ "type": "integer", "minimum": 0, "maximum": 100_000 })),
        "exchange_every_steps": or_null(json!({ "type": "integer", "minimum": 1, "maximum": u64::MAX })),
        "hinf": or_null(object(json!({
            "gamma": or_null(json!({ "type": "number", "exclusiveMinimum": 1.0 })),
            "w1": axes(None), "w2": axes(None), "w3": axes(None), "w4": axes(None),
            "gains": or_null(json!({
                "type": "object", "additionalProperties": false, "required": ["k_p", "k_v", "k_zeta", "k_eta"],
                "description": "Explicit gains, checked against Theorem 2",
                "properties": {
                    "k_p": required_axes(None), "k_v": required_axes(None),
                    "k_zeta": required_axes(None), "k_eta": required_axes(None),
                },
            })),
        }))),
        "ibs": or_null(object(json!({ "b": axes(None), "c": axes(None), "k": axes(None) }))),
        "hinf_i": or_null(object(json!({ "observer_rad_s": axes(Some(MAX_OBSERVER_RAD_S)) }))),
        "wind": or_null(json!({ "oneOf": [
            { "type": "object", "additionalProperties": false, "required": ["constant"], "properties": {
                "constant": { "type": "object", "additionalProperties": false, "required": ["force_n"],
                    "properties": { "force_n": forces(-MAX_WIND_N) } } } },
            { "type": "object", "additionalProperties": false, "required": ["gust"], "properties": {
                "gust": { "type": "object", "additionalProperties": false,
                    "required": ["mean_n", "amplitude_n", "omega_rad_s"],
                    "properties": {
                        "mean_n": forces(-MAX_WIND_N), "amplitude_n": forces(-MAX_WIND_N),
                        "omega_rad_s": { "type": "number", "minimum": 0.0, "maximum": MAX_WIND_OMEGA_RAD_S },
                    } } } },
        ] })),
        "gusts": or_null(json!({
            "type": "object", "additionalProperties": false, "required": ["amplitude_n", "period_s", "seed"],
            "properties": {
                "amplitude_n": forces(0.0),
                "period_s": { "type": "number", "description": "At least dt_s", "exclusiveMinimum": 0.0, "maximum": MAX_GUST_PERIOD_S },
                "seed": { "type": "integer", "minimum": 0, "maximum": u64::MAX },
            },
        })),
    }));
    schema["description"] = json!(
        "The base mission (a run configuration without controller, vehicle_controllers, circumstance and log_hz: \
        the campaign lists its controllers and samples the world)"
    );
    schema
}

/// The schema of the request body.
#[must_use]
pub fn body() -> Value {
    let mut schema = object(json!({
        "samples": or_null(json!({ "type": "integer", "minimum": 1, "maximum": MAX_SAMPLES, "description": "Default 1000" })),
        "seed": or_null(json!({ "type": "integer", "minimum": 0, "maximum": i64::MAX, "description": "Default 1" })),
        "controllers": or_null(json!({
            "type": "array", "minItems": 1, "maxItems": MAX_CONTROLLERS, "uniqueItems": true,
            "items": { "enum": CONTROLLERS }, "description": "Default [\"hinf\", \"ibs\"]; every one flies every world",
        })),
        "pulses_on": or_null(json!({ "enum": ["all", "leader"], "description": "Who the force pulses hit (default all)" })),
        "geometry": or_null(json!({
            "type": "object", "additionalProperties": false, "required": ["d_m", "rho_rad", "sigma_rad"],
            "description": "The follower geometry instead of the scenario's",
            "properties": {
                "d_m": { "type": "number", "exclusiveMinimum": 0.0, "maximum": 100.0 },
                "rho_rad": { "type": "number" }, "sigma_rad": { "type": "number" },
            },
        })),
        "mission": mission(),
        "success": or_null(object(json!({
            "formation_rmse_after_m": or_null(json!({ "type": "number", "exclusiveMinimum": 0.0, "description": "Default 0.05" })),
            "min_separation_m": or_null(json!({ "type": "number", "minimum": 0.0 })),
        }))),
        "params": params(),
    }));
    schema["description"] = json!(
        "A robustness campaign: the content of a campaign TOML file (swarm campaign --config, campaign.toml) as JSON"
    );
    schema
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether `schema` admits `null` (a `oneOf` with a `null` branch, or `type: null`).
    fn admits_null(schema: &Value) -> bool {
        schema["type"] == "null" || schema["oneOf"].as_array().is_some_and(|b| b.iter().any(admits_null))
    }

    /// The object branch of an optional object (`or_null(object(...))`).
    fn object_of(schema: &Value) -> &Value {
        schema["oneOf"].as_array().and_then(|b| b.iter().find(|s| s["type"] == "object")).unwrap_or(schema)
    }

    #[test]
    fn the_explicit_gains_are_not_nullable_because_sim_requires_them() {
        // Schemathesis found this mismatch: `k_zeta: null` was schema-valid and answered 400.
        let hinf = object_of(&body()["properties"]["mission"]["properties"]["hinf"]).clone();
        let gains = object_of(&hinf["properties"]["gains"]).clone();
        for name in ["k_p", "k_v", "k_zeta", "k_eta"] {
            assert!(!admits_null(&gains["properties"][name]), "{name} admits null");
            let mut given = json!({ "k_p": 1.0, "k_v": 1.0, "k_zeta": 1.0, "k_eta": 1.0 });
            given[name] = Value::Null;
            assert!(
                serde_json::from_value::<sim::config::HinfGainsConfig>(given).is_err(),
                "{name}: null refused"
            );
        }
        assert!(admits_null(&hinf["properties"]["w1"]), "an optional weight may be null");
        assert!(serde_json::from_value::<sim::config::HinfConfig>(json!({ "w1": null })).is_ok());
    }
}
