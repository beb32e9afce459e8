//! Request bodies to wire messages, refusing exactly what the flight core refuses: every rule
//! lives in `control` / `sim` ([`sim::config::RunConfig::resolve`], Theorem 2 checks,
//! [`control::formation`]); this module only maps their errors onto request field paths.
//!
//! Order: parse (400 on shape errors), then every value check (422); what passes goes to the
//! coordinator, which checks it again with the same rules (and the live roster).

use control::formation::{check_separation, shape, Geometry, GeometryError};
use control::GainError;
use sim::config::{ConfigError, HinfConfig, HinfGainsConfig, HinfIConfig, IbsConfig, RunConfig};
use sim::scenario::{Scenario, ScenarioError, WAYPOINTS};
use wire::{
    bounds, AgentId, ClockMode, FormationSpec, HinfGainSet, HinfWeights, IbsGainSet, MissionSpec,
    WaypointReference as WireReference,
};

use crate::api::body::{
    AxesBody, ClockBody, FormationBody, FormationChangeBody, GeometryBody, MissionBody, WaypointReference,
};
use crate::error::AppError;

pub use control::formation::MIN_SEPARATION_M;
/// The named formation shapes (`control::formation::shape`).
pub const SHAPES: [&str; 4] = ["line", "v", "column", "ring"];
/// Spacing of a named shape when the body gives none (m).
pub const DEFAULT_SPACING_M: f64 = 2.0;
/// Shortest mission: one control step of the core (s).
pub const MIN_DURATION_S: f64 = 1e-3;
/// Default exchange period: 50 Hz at the core's 1 ms step.
pub const DEFAULT_PUBLISH_EVERY_STEPS: u32 = 20;

/// Parses a JSON body, naming the offending field on failure (400).
pub fn parse<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, AppError> {
    // Every REST body is a JSON object, as the schema says; serde would also take a struct
    // written as an array (`[]`), which the schema forbids.
    if bytes.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
        return Err(AppError::Malformed { field: "body".into(), reason: "must be a JSON object".into() });
    }
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value = serde_path_to_error::deserialize(&mut de).map_err(malformed)?;
    de.end().map_err(|e| AppError::Malformed { field: "body".into(), reason: e.to_string() })?;
    Ok(value)
}

/// [`parse`] for a body whose type is not the web's own (`sim`'s campaign file, which has no
/// per-field `integer` deserializer like [`crate::api::body`]'s): JSON Schema's `integer`
/// includes `30.0`, so every integral number is handed to serde as an integer first. A float
/// field takes an integer as readily; `-0.0` and numbers beyond 2^53 stay as they are.
pub fn parse_integral<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, AppError> {
    let mut value: serde_json::Value = parse(bytes)?;
    integral(&mut value);
    serde_path_to_error::deserialize(value).map_err(malformed)
}

/// Every integral float in `value` as an integer (see [`parse_integral`]).
fn integral(value: &mut serde_json::Value) {
    use serde_json::Value;
    // 2^53: every integer up to it is exactly a double, and the cast below is exact.
    const EXACT: f64 = 9_007_199_254_740_992.0;
    match value {
        Value::Number(n) if n.is_f64() => {
            let whole =
                |x: &f64| x.fract() == 0.0 && x.abs() <= EXACT && !(*x == 0.0 && x.is_sign_negative());
            if let Some(x) = n.as_f64().filter(whole) {
                *value = Value::from(x as i64);
            }
        }
        Value::Array(items) => items.iter_mut().for_each(integral),
        Value::Object(fields) => fields.values_mut().for_each(integral),
        _ => {}
    }
}

/// A deserialisation error as the 400 that names its field.
fn malformed<E: std::fmt::Display>(e: serde_path_to_error::Error<E>) -> AppError {
    let path = e.path().to_string();
    let reason = e.inner().to_string();
    let mut field = if path == "." { String::new() } else { path };
    if let Some(rest) = reason.strip_prefix("unknown field `") {
        // The path already ends with the unknown name, except at the top level.
        let name = rest.split('`').next().unwrap_or_default();
        if field.is_empty() {
            field = name.to_string();
        }
    }
    if field.is_empty() {
        field = "body".into();
    }
    AppError::Malformed { field, reason }
}

fn config_error(e: ConfigError) -> AppError {
    match e {
        ConfigError::Scenario(ScenarioError::UnknownScenario(_)) => AppError::invalid("scenario", e),
        ConfigError::Scenario(ScenarioError::UnknownCircumstance(_)) => AppError::invalid("circumstance", e),
        ConfigError::Gains(g) => gain_error(g, "gains"),
        ConfigError::IbsGains(g) => gain_error(g, "ibs"),
        ConfigError::HinfIGains(g) => gain_error(g, "gains"),
        ConfigError::Invalid { field: "observer_rad_s", reason } => {
            AppError::invalid("hinf_i.observer_rad_s", reason)
        }
        ConfigError::Invalid { field, reason } => AppError::invalid(field, reason),
        ConfigError::Parse(reason) => AppError::Malformed { field: "body".into(), reason },
    }
}

fn gain_error(e: GainError, group: &str) -> AppError {
    let field = match &e {
        GainError::Gamma(_) | GainError::IntegralGamma(_) => "gamma".to_string(),
        GainError::ObserverBandwidth { .. } => "hinf_i.observer_rad_s".to_string(),
        GainError::NotFinite { name, .. } | GainError::NotPositive { name, .. } => match *name {
            "W1" | "W2" | "W3" | "W4" => format!("weights.{}", name.to_lowercase()),
            "J" => "inertia".to_string(),
            n => format!("{group}.{}", n.to_lowercase()),
        },
        GainError::Violated(_) => group.to_string(),
    };
    AppError::invalid(field, e)
}

fn geometry_error(e: GeometryError, field: &str) -> AppError {
    let field = match &e {
        GeometryError::Distance(_) => format!("{field}.d_m"),
        GeometryError::Angle { name, .. } => format!("{field}.{name}_rad"),
        GeometryError::UnknownShape(_) => format!("{field}.shape"),
        GeometryError::Spacing(_) => format!("{field}.spacing_m"),
        GeometryError::TooClose { .. } => field.to_string(),
    };
    AppError::invalid(field, e)
}

fn check_reference(r: &WaypointReference) -> Result<Scenario, AppError> {
    if r.waypoints.len() < 2 {
        return Err(AppError::invalid(
            "reference.waypoints",
            format!("needs at least 2 points, got {}", r.waypoints.len()),
        ));
    }
    for (i, p) in r.waypoints.iter().enumerate() {
        if let Some(x) = p.iter().find(|x| !x.is_finite()) {
            return Err(AppError::invalid(
                format!("reference.waypoints[{i}]"),
                format!("must be finite, got {x}"),
            ));
        }
    }
    if !(r.speed_mps.is_finite() && r.speed_mps > 0.0) {
        return Err(AppError::invalid(
            "reference.speed_mps",
            format!("must be a finite speed > 0 m/s, got {}", r.speed_mps),
        ));
    }
    // What is left (the speed limit) is the flight core's own rule.
    Scenario::waypoints(&r.waypoints, r.speed_mps).map_err(|e| AppError::invalid("reference.speed_mps", e))
}

/// The scenario a mission body flies: its waypoint reference, else its named scenario
/// (default `path1`).
pub fn scenario_of(body: &MissionBody) -> Result<Scenario, AppError> {
    match &body.reference {
        Some(r) => check_reference(r),
        None => Scenario::named(body.scenario.as_deref().unwrap_or("path1"))
            .map_err(|e| AppError::invalid("scenario", e)),
    }
}

/// Validates a formation for `followers` followers into its wire form.
pub fn formation(
    body: Option<&FormationBody>,
    scenario: &Scenario,
    followers: u32,
) -> Result<FormationSpec, AppError> {
    let n = followers as usize;
    let (spec, geometries) = match body {
        Some(FormationBody { shape: Some(_), geometry: Some(_), .. }) => {
            return Err(AppError::invalid(
                "formation",
                "give either shape (with spacing_m) or geometry, not both",
            ));
        }
        Some(FormationBody { geometry: Some(_), spacing_m: Some(_), .. }) => {
            return Err(AppError::invalid("formation.spacing_m", "only applies to a named shape"));
        }
        Some(FormationBody { shape: Some(name), spacing_m, .. }) => {
            let spacing_m = spacing_m.unwrap_or(DEFAULT_SPACING_M);
            let gs = shape(name, n, spacing_m).map_err(|e| geometry_error(e, "formation"))?;
            (FormationSpec::Shape { name: name.clone(), spacing_m }, gs)
        }
        Some(FormationBody { geometry: Some(list), .. }) => {
            if list.len() != n {
                return Err(AppError::invalid(
                    "formation.geometry",
                    format!("needs one geometry per follower: {n}, got {}", list.len()),
                ));
            }
            let gs: Vec<Geometry> =
                list.iter().map(|&g: &GeometryBody| wire::Geometry::from(g).into()).collect();
            for (i, g) in gs.iter().enumerate() {
                g.validate().map_err(|e| geometry_error(e, &format!("formation.geometry[{i}]")))?;
            }
            (explicit(&gs), gs)
        }
        Some(FormationBody { spacing_m: Some(_), .. }) => {
            return Err(AppError::invalid("formation.shape", "is required with spacing_m"));
        }
        None | Some(FormationBody { .. }) => {
            let gs: Vec<Geometry> = scenario.followers(n).into_iter().map(|(g, _)| g).collect();
            (explicit(&gs), gs)
        }
    };
    check_separation(&geometries, MIN_SEPARATION_M).map_err(|e| geometry_error(e, "formation"))?;
    Ok(spec)
}

fn explicit(gs: &[Geometry]) -> FormationSpec {
    FormationSpec::Explicit(gs.iter().map(|&g| g.into()).collect())
}

/// An unknown leader is a conflict with the swarm's current state (409), not a bad value: the
/// same request succeeds once that agent is up.
fn check_leader(leader: Option<u32>, roster: &[AgentId]) -> Result<Option<AgentId>, AppError> {
    let Some(id) = leader else { return Ok(None) };
    let id = AgentId(id);
    if roster.contains(&id) {
        return Ok(Some(id));
    }
    let known: Vec<String> = roster.iter().map(ToString::to_string).collect();
    let known = if known.is_empty() { "none".to_string() } else { known.join(", ") };
    Err(AppError::Conflict(format!("leader: unknown agent {id} (known agents: {known})")))
}

fn bound(e: bounds::BoundError) -> AppError {
    AppError::invalid(e.field, e.reason)
}

fn check_axes(field: &str, a: Option<AxesBody>) -> Result<(), AppError> {
    let values = match a {
        None => return Ok(()),
        Some(AxesBody::All(x)) => vec![(field.to_string(), x)],
        Some(AxesBody::Each(v)) => v.iter().enumerate().map(|(i, x)| (format!("{field}[{i}]"), *x)).collect(),
    };
    for (f, x) in values {
        bounds::positive(&f, x, bounds::MAX_GAIN).map_err(bound)?;
    }
    Ok(())
}

/// The documented bounds (`wire::bounds`, stated in the OpenAPI document too) of every number
/// of a formation, under the REST field names.
fn formation_bounds(f: &FormationBody) -> Result<(), AppError> {
    if let Some(s) = f.spacing_m {
        bounds::positive("formation.spacing_m", s, bounds::MAX_SPACING_M).map_err(bound)?;
    }
    if let Some(list) = &f.geometry {
        bounds::count("formation.geometry", list.len(), 1, bounds::MAX_FOLLOWERS as usize).map_err(bound)?;
        for (i, g) in list.iter().enumerate() {
            bounds::geometry(&format!("formation.geometry[{i}]"), &(*g).into()).map_err(bound)?;
        }
    }
    Ok(())
}

/// The documented bounds of a mission body's numbers, under the REST field names. Runs after
/// the core's rules, whose messages say more, and catches what they let through (huge values).
fn mission_bounds(body: &MissionBody) -> Result<(), AppError> {
    if let Some(g) = body.gamma {
        bounds::within("gamma", g, bounds::MIN_GAMMA, bounds::MAX_GAMMA).map_err(bound)?;
    }
    if let Some(d) = body.duration_s {
        bounds::within("duration_s", d, MIN_DURATION_S, bounds::MAX_DURATION_S).map_err(bound)?;
    }
    if let Some(n) = body.publish_every_steps {
        let max = bounds::MAX_PUBLISH_EVERY_STEPS as usize;
        bounds::count("publish_every_steps", n as usize, 1, max).map_err(bound)?;
    }
    if let Some(f) = &body.formation {
        formation_bounds(f)?;
    }
    if let Some(r) = &body.reference {
        let wire = WireReference { points_m: r.waypoints.clone(), cruise_mps: r.speed_mps };
        bounds::waypoints("reference", &wire).map_err(|e| {
            let field = e.field.replace("points_m", "waypoints").replace("cruise_mps", "speed_mps");
            AppError::invalid(field, e.reason)
        })?;
    }
    if let Some(w) = &body.weights {
        for (n, a) in [("w1", w.w1), ("w2", w.w2), ("w3", w.w3), ("w4", w.w4)] {
            check_axes(&format!("weights.{n}"), a)?;
        }
    }
    if let Some(g) = &body.gains {
        for (n, a) in [("k_p", g.k_p), ("k_v", g.k_v), ("k_zeta", g.k_zeta), ("k_eta", g.k_eta)] {
            check_axes(&format!("gains.{n}"), Some(a))?;
        }
    }
    if let Some(i) = &body.ibs {
        for (n, a) in [("b", i.b), ("c", i.c), ("k", i.k)] {
            check_axes(&format!("ibs.{n}"), a)?;
        }
    }
    Ok(())
}

/// Validates a mission request against the core's rules and the current roster.
pub fn mission(body: &MissionBody, roster: &[AgentId]) -> Result<MissionSpec, AppError> {
    if body.scenario.is_some() && body.reference.is_some() {
        return Err(AppError::invalid("reference", "give either scenario or reference, not both"));
    }
    let flown = scenario_of(body)?;
    let scenario = if body.reference.is_some() {
        WAYPOINTS.to_string()
    } else {
        body.scenario.clone().unwrap_or_else(|| "path1".into())
    };
    let controller = body.controller.clone().unwrap_or_else(|| "hinf".into());
    let circumstance = body.circumstance.clone().unwrap_or_else(|| "nominal".into());
    let followers = body.followers.unwrap_or(1);
    let weights = body.weights.clone().unwrap_or_default();
    let hinf = (body.gamma.is_some() || body.weights.is_some() || body.gains.is_some()).then(|| HinfConfig {
        gamma: body.gamma,
        w1: weights.w1.map(Into::into),
        w2: weights.w2.map(Into::into),
        w3: weights.w3.map(Into::into),
        w4: weights.w4.map(Into::into),
        gains: body.gains.as_ref().map(|g| HinfGainsConfig {
            k_p: g.k_p.into(),
            k_v: g.k_v.into(),
            k_zeta: g.k_zeta.into(),
            k_eta: g.k_eta.into(),
        }),
    });
    let hinf_i =
        body.hinf_i.as_ref().map(|h| HinfIConfig { observer_rad_s: h.observer_rad_s.map(Into::into) });
    let ibs = body.ibs.as_ref().map(|i| IbsConfig {
        b: i.b.map(Into::into),
        c: i.c.map(Into::into),
        k: i.k.map(Into::into),
    });
    let config = RunConfig {
        // A waypoint mission is checked with path1 in its place: only its gains and timing
        // matter here, and the reference was checked above.
        scenario: body.scenario.clone(),
        circumstance: Some(circumstance.clone()),
        controller: Some(controller.clone()),
        followers: Some(followers as usize),
        duration_s: body.duration_s,
        hinf,
        ibs,
        hinf_i,
        ..RunConfig::default()
    };
    let (run, _) = config.resolve().map_err(config_error)?;
    if let Some(kind) = run.controllers.iter().find(|k| !k.flies_missions()) {
        return Err(AppError::invalid("controller", format!("{kind} is for offline comparison only")));
    }
    if run.controllers.contains(&sim::ControllerKind::HinfI) && body.gains.is_some() {
        return Err(AppError::invalid("gains", "hinf-i designs its gains from gamma and the weights"));
    }
    if body.hinf_i.is_some() && !run.controllers.contains(&sim::ControllerKind::HinfI) {
        return Err(AppError::invalid("hinf_i", "only hinf-i has an observer: set controller = \"hinf-i\""));
    }
    let formation = formation(body.formation.as_ref(), &flown, followers)?;
    let publish_every_steps = body.publish_every_steps.unwrap_or(DEFAULT_PUBLISH_EVERY_STEPS);
    if publish_every_steps == 0 {
        return Err(AppError::invalid("publish_every_steps", "must be at least 1"));
    }
    mission_bounds(body)?;
    // A waypoint path sets the duration itself when the body gives none.
    bounds::duration_s("duration_s", body.duration_s.unwrap_or(flown.duration_s)).map_err(|e| {
        AppError::invalid("reference", format!("the path takes too long to fly: {}", e.reason))
    })?;
    let leader = check_leader(body.leader, roster)?;
    // The resolved values (defaults filled in per axis) go over the wire, only where the body
    // asked for something: otherwise the coordinator's own defaults apply.
    let d = &run.hinf_design;
    let weights = body.weights.is_some().then(|| HinfWeights {
        w1: d.w1.into(),
        w2: d.w2.into(),
        w3: d.w3.into(),
        w4: d.w4.into(),
    });
    let g = &run.hinf_gains;
    let hinf_gains = body.gains.is_some().then(|| HinfGainSet {
        k_p: g.k_p.into(),
        k_v: g.k_v.into(),
        k_zeta: g.k_zeta.into(),
        k_eta: g.k_eta.into(),
    });
    let i = &run.ibs_gains;
    let ibs_gains = body.ibs.is_some().then(|| IbsGainSet { b: i.b.into(), c: i.c.into(), k: i.k.into() });
    let reference = body
        .reference
        .as_ref()
        .map(|r| WireReference { points_m: r.waypoints.clone(), cruise_mps: r.speed_mps });
    let clock = match body.clock.unwrap_or(ClockBody::Realtime) {
        ClockBody::Lockstep => ClockMode::Lockstep,
        ClockBody::Realtime => ClockMode::Realtime,
    };
    Ok(MissionSpec {
        scenario,
        controller,
        gamma: body.gamma,
        formation,
        followers,
        leader,
        clock,
        duration_s: body.duration_s,
        circumstance,
        publish_every_steps,
        reference,
        weights,
        hinf_gains,
        ibs_gains,
        failsafe: None,
        observer_rad_s: body.hinf_i.is_some().then(|| run.hinf_i_design.observer_rad_s.into()),
    })
}

/// Validates a formation change of a mission flying `scenario` with `followers` followers
/// into the `Reform` request's formation and leader (`None`: keep).
pub fn formation_change(
    body: &FormationChangeBody,
    scenario: &Scenario,
    followers: u32,
    roster: &[AgentId],
) -> Result<(Option<FormationSpec>, Option<AgentId>), AppError> {
    if body.formation.is_none() && body.leader.is_none() {
        return Err(AppError::invalid("formation", "give a formation, a leader, or both"));
    }
    let formation = body.formation.as_ref().map(|f| formation(Some(f), scenario, followers)).transpose()?;
    if let Some(f) = &body.formation {
        formation_bounds(f)?;
    }
    Ok((formation, check_leader(body.leader, roster)?))
}

#[cfg(test)]
mod tests;
