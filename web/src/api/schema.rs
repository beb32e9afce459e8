//! The bounds and statuses of the OpenAPI document, from the same constants the handlers
//! check (`wire::bounds`, [`crate::validate`], [`crate::ws`]), so that the document tells the
//! truth: a schema-valid request is never refused as malformed or out of range, and what is
//! refused as such is schema-invalid. utoipa's attributes take literals only, hence this pass
//! over the generated document.
//!
//! What a schema cannot state stays a documented 409 or 422: 409 when the swarm's state decides
//! (agents live, a mission running, a known leader), 422 when a rule ties several fields
//! together (Theorem 2 for explicit gains, the minimum separation of the laid-out formation,
//! one geometry per follower, either `scenario` or `reference`, a waypoint path that takes longer
//! than the maximum duration).

use serde_json::{json, Map, Value};
use sim::scenario::{CIRCUMSTANCES, SCENARIOS};
use wire::bounds::{
    MAX_ANGLE_RAD, MAX_COORDINATE_M, MAX_CRUISE_MPS, MAX_DURATION_S, MAX_FOLLOWERS, MAX_GAIN, MAX_GAMMA,
    MAX_OBSERVER_RAD_S, MAX_PUBLISH_EVERY_STEPS, MAX_SPACING_M, MAX_WAYPOINTS, MIN_CRUISE_MPS, MIN_GAMMA,
};

use super::history::{MAX_HISTORY_POINTS, MIN_HISTORY_POINTS};
use super::MAX_BODY_BYTES;
use crate::validate::{MIN_DURATION_S, SHAPES};
use crate::ws::{MAX_HZ, MIN_HZ};

/// `null` allowed too: every optional body field may be given as `null`.
fn names_or_null(names: &[&str]) -> Value {
    let mut list: Vec<Value> = names.iter().map(|n| json!(n)).collect();
    list.push(Value::Null);
    json!({ "enum": list })
}

fn positive(max: f64) -> Value {
    json!({ "type": "number", "exclusiveMinimum": 0.0, "maximum": max })
}

/// `(schema, property, keywords merged into the property's schema)`.
fn property_bounds() -> Vec<(&'static str, &'static str, Value)> {
    let angle = json!({ "minimum": -MAX_ANGLE_RAD, "maximum": MAX_ANGLE_RAD });
    vec![
        ("MissionBody", "scenario", names_or_null(&SCENARIOS)),
        ("MissionBody", "controller", names_or_null(&["hinf", "ibs", "hinf-i"])),
        ("MissionBody", "circumstance", names_or_null(&CIRCUMSTANCES)),
        ("MissionBody", "gamma", json!({ "minimum": MIN_GAMMA, "maximum": MAX_GAMMA })),
        ("MissionBody", "followers", json!({ "minimum": 1, "maximum": MAX_FOLLOWERS })),
        ("MissionBody", "leader", json!({ "minimum": 0, "maximum": u32::MAX })),
        ("MissionBody", "duration_s", json!({ "minimum": MIN_DURATION_S, "maximum": MAX_DURATION_S })),
        ("MissionBody", "publish_every_steps", json!({ "minimum": 1, "maximum": MAX_PUBLISH_EVERY_STEPS })),
        ("FormationChangeBody", "leader", json!({ "minimum": 0, "maximum": u32::MAX })),
        (
            "EStopBody",
            "agents",
            json!({
                "maxItems": wire::EStop::MAX_AGENTS,
                "items": { "type": "integer", "minimum": 0, "maximum": u32::MAX },
            }),
        ),
        ("FormationBody", "shape", names_or_null(&SHAPES)),
        ("FormationBody", "spacing_m", json!({ "exclusiveMinimum": 0.0, "maximum": MAX_SPACING_M })),
        ("FormationBody", "geometry", json!({ "minItems": 1, "maxItems": MAX_FOLLOWERS })),
        ("GeometryBody", "d_m", json!({ "exclusiveMinimum": 0.0, "maximum": MAX_SPACING_M })),
        ("GeometryBody", "rho_rad", angle.clone()),
        ("GeometryBody", "sigma_rad", angle),
        (
            "WaypointReference",
            "waypoints",
            json!({
                "minItems": 2,
                "maxItems": MAX_WAYPOINTS,
                "items": {
                    "type": "array", "minItems": 3, "maxItems": 3,
                    "items": { "type": "number", "minimum": -MAX_COORDINATE_M, "maximum": MAX_COORDINATE_M },
                },
            }),
        ),
        ("WaypointReference", "speed_mps", json!({ "minimum": MIN_CRUISE_MPS, "maximum": MAX_CRUISE_MPS })),
    ]
}

/// Statuses every operation documents on top of its own: the last-resort 500 of a caught panic.
fn common_responses(op: &mut Map<String, Value>) {
    let problem =
        json!({ "application/problem+json": { "schema": { "$ref": "#/components/schemas/Problem" } } });
    let responses = op.entry("responses").or_insert_with(|| json!({}));
    if let Some(r) = responses.as_object_mut() {
        r.entry("500").or_insert_with(
            || json!({ "description": "A bug in this service (a caught panic, logged)", "content": problem }),
        );
    }
}

fn parameter<'a>(op: &'a mut Map<String, Value>, name: &str) -> Option<&'a mut Map<String, Value>> {
    op.get_mut("parameters")?
        .as_array_mut()?
        .iter_mut()
        .find(|p| p["name"].as_str().is_some_and(|n| n.eq_ignore_ascii_case(name)))?
        .get_mut("schema")?
        .as_object_mut()
}

fn merge(target: &mut Map<String, Value>, extra: &Value) {
    if let Some(extra) = extra.as_object() {
        for (k, v) in extra {
            target.insert(k.clone(), v.clone());
        }
    }
}

/// The headers of a WebSocket upgrade, required on the telemetry routes.
fn upgrade_headers(op: &mut Map<String, Value>) {
    let header = |name: &str, schema: Value, description: &str| {
        let mut h = json!({ "name": name, "in": "header", "required": true });
        h["schema"] = schema;
        h["description"] = json!(description);
        h
    };
    let params = op.entry("parameters").or_insert_with(|| json!([]));
    if let Some(list) = params.as_array_mut() {
        // What axum checks: a token `upgrade` in Connection, `websocket` in Upgrade, any case.
        let token = "[!#$%&'*+.^_`|~0-9A-Za-z-]+";
        let connection = format!("^({token} *, *)*[Uu][Pp][Gg][Rr][Aa][Dd][Ee]( *, *{token})*$");
        list.push(header(
            "Connection",
            json!({ "type": "string", "pattern": connection }),
            "WebSocket upgrade",
        ));
        list.push(header(
            "Upgrade",
            json!({ "type": "string", "pattern": "^[Ww][Ee][Bb][Ss][Oo][Cc][Kk][Ee][Tt]$" }),
            "WebSocket upgrade",
        ));
        list.push(header("Sec-WebSocket-Version", json!({ "type": "string", "enum": ["13"] }), "RFC 6455"));
        list.push(header(
            "Sec-WebSocket-Key",
            json!({ "type": "string", "pattern": "^[A-Za-z0-9+/]{22}==$" }),
            "RFC 6455: 16 random bytes, base64",
        ));
    }
}

/// Writes the bounds into `doc` (the served OpenAPI document as JSON). Returns the places it
/// expected and did not find (empty unless a type or route was renamed; a test checks).
pub fn annotate(doc: &mut Value) -> Vec<String> {
    let mut missing = Vec::new();
    for (schema, prop, extra) in property_bounds() {
        match doc
            .pointer_mut(&format!("/components/schemas/{schema}/properties/{prop}"))
            .and_then(Value::as_object_mut)
        {
            Some(target) => merge(target, &extra),
            None => missing.push(format!("{schema}.{prop}")),
        }
    }
    // A formation change asks for something: a formation or a leader (not null).
    match doc.pointer_mut("/components/schemas/FormationChangeBody").and_then(Value::as_object_mut) {
        Some(change) => {
            let given = |field: &str, ty: &str| json!({ "required": [field], "properties": { field: { "type": ty } } });
            change.insert("anyOf".into(), json!([given("formation", "object"), given("leader", "number")]));
        }
        None => missing.push("FormationChangeBody".into()),
    }
    match doc.pointer_mut("/components/schemas/CampaignBody") {
        Some(body) => *body = super::campaign_schema::body(),
        None => missing.push("CampaignBody".into()),
    }
    match doc.pointer_mut("/components/schemas/AxesBody") {
        Some(axes) => {
            *axes = json!({
                "description": "One number for every axis, or [x, y, z] (attitude: [phi, theta, psi]); each > 0",
                "oneOf": [positive(MAX_GAIN), { "type": "array", "items": positive(MAX_GAIN), "minItems": 3, "maxItems": 3 }],
            });
        }
        None => missing.push("AxesBody".into()),
    }
    // hinf-i's observer bandwidth has its own, tighter bound than a gain's.
    match doc.pointer_mut("/components/schemas/HinfIBody/properties/observer_rad_s") {
        Some(l) => {
            let one = positive(MAX_OBSERVER_RAD_S);
            *l = json!({
                "description": "Observer bandwidth L (rad/s): one for every axis or [x, y, z]; each in (0, 1000]",
                "oneOf": [{ "type": "null" }, one, { "type": "array", "items": one, "minItems": 3, "maxItems": 3 }],
            });
        }
        None => missing.push("HinfIBody.observer_rad_s".into()),
    }
    let Some(paths) = doc.get_mut("paths").and_then(Value::as_object_mut) else {
        missing.push("paths".into());
        return missing;
    };
    for (path, item) in paths.iter_mut() {
        let Some(item) = item.as_object_mut() else { continue };
        for (_, op) in item.iter_mut() {
            let Some(op) = op.as_object_mut() else { continue };
            common_responses(op);
            if let Some(id) = parameter(op, "id") {
                merge(id, &json!({ "minimum": 0, "maximum": u64::MAX }));
            }
            if let Some(hz) = parameter(op, "hz") {
                merge(hz, &json!({ "minimum": MIN_HZ, "maximum": MAX_HZ }));
            }
            if let Some(points) = parameter(op, "max_points") {
                merge(points, &json!({ "minimum": MIN_HISTORY_POINTS, "maximum": MAX_HISTORY_POINTS }));
            }
            if let Some(key) = parameter(op, "Idempotency-Key") {
                merge(key, &json!({ "minLength": 1, "maxLength": 255, "pattern": "^[!-~]([ -~]*[!-~])?$" }));
            }
            if let Some(name) = parameter(op, "name") {
                merge(name, &json!({ "pattern": "^(cdf|sensitivity|vs_[a-z0-9_]+)\\.svg$" }));
            }
            if path.ends_with("/telemetry") || path.ends_with("/progress") {
                upgrade_headers(op);
            }
            if op.contains_key("requestBody") {
                if let Some(r) = op.get_mut("responses").and_then(Value::as_object_mut) {
                    r.entry("413").or_insert_with(|| {
                        json!({
                            "description": format!("The body is larger than {MAX_BODY_BYTES} bytes"),
                            "content": { "application/problem+json": { "schema": { "$ref": "#/components/schemas/Problem" } } },
                        })
                    });
                }
            }
        }
    }
    missing
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_bound_lands_in_the_served_document() {
        let mut doc = serde_json::to_value(super::super::api_routes().1).expect("document");
        assert_eq!(annotate(&mut doc), Vec::<String>::new(), "renamed schema or route");
        let at = |p: &str| doc.pointer(p).cloned().unwrap_or(Value::Null);
        assert_eq!(at("/components/schemas/MissionBody/properties/followers/maximum"), json!(MAX_FOLLOWERS));
        assert_eq!(
            at("/components/schemas/MissionBody/properties/duration_s/maximum"),
            json!(MAX_DURATION_S)
        );
        assert_eq!(
            at("/components/schemas/WaypointReference/properties/waypoints/maxItems"),
            json!(MAX_WAYPOINTS)
        );
        let create = at("/paths/~1api~1missions/post/responses");
        for status in ["201", "400", "401", "409", "413", "422", "500", "503"] {
            assert!(create.get(status).is_some(), "POST /api/missions documents {status}");
        }
        let campaign = "/components/schemas/CampaignBody/properties";
        assert_eq!(at(&format!("{campaign}/samples/oneOf/1/maximum")), json!(crate::campaigns::MAX_SAMPLES));
        assert_eq!(
            at(&format!("{campaign}/params/properties/mass_factor/oneOf/3/properties/fixed/minimum")),
            json!(0.2)
        );
        assert_eq!(
            at(&format!("{campaign}/mission/properties/followers/oneOf/1/maximum")),
            json!(MAX_FOLLOWERS)
        );
        let start = at("/paths/~1api~1campaigns/post/responses");
        for status in ["202", "400", "401", "409", "413", "422", "500"] {
            assert!(start.get(status).is_some(), "POST /api/campaigns documents {status}");
        }
        let too_long = format!("The body is longer than {} bytes", sim::campaign::config::MAX_TEXT_BYTES);
        assert_eq!(start["413"]["description"], too_long.as_str(), "the literal follows sim's bound");
        let progress = at("/paths/~1api~1campaigns~1{id}~1progress/get/parameters");
        assert!(
            progress.as_array().into_iter().flatten().any(|p| p["name"] == "Sec-WebSocket-Key"),
            "{progress}"
        );
        let history = at("/paths/~1api~1missions~1{id}~1history/get/parameters");
        let points = history.as_array().into_iter().flatten().find(|p| p["name"] == "max_points");
        assert_eq!(
            points.map(|p| (p["schema"]["minimum"].clone(), p["schema"]["maximum"].clone())),
            Some((json!(MIN_HISTORY_POINTS), json!(MAX_HISTORY_POINTS)))
        );
        let telemetry = at("/paths/~1api~1telemetry/get");
        assert!(telemetry["responses"].get("101").is_some());
        let headers: Vec<&str> = telemetry["parameters"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|p| p["name"].as_str())
            .collect();
        assert!(headers.contains(&"Sec-WebSocket-Key") && headers.contains(&"Upgrade"), "{headers:?}");
    }
}
