//! The decoder's free helpers: mission-time ticks, nanosecond stamps, the follower's target
//! point, reference paths and the scene markers Foxglove draws.

use super::*;

/// Whether mission time `t_s` has reached the tick `*next_s`; if so `*next_s` moves to the
/// first tick of `period_s` after `t_s`. Ticks are multiples of the period, compared with a
/// margin far below a control step so that `k dt` landing a rounding error short of a tick
/// still counts. A period of 0 is due every time.
pub(super) fn due(t_s: f64, next_s: &mut f64, period_s: f64) -> bool {
    const EPS: f64 = 1e-9;
    if period_s <= 0.0 {
        return true;
    }
    if t_s + EPS < *next_s {
        return false;
    }
    *next_s = ((t_s / period_s + 1e-6).floor() + 1.0) * period_s;
    true
}

/// Seconds (finite, >= 0 by the wire bounds) to ns.
pub(super) fn ns(t_s: f64) -> u64 {
    (t_s.max(0.0) * 1e9).round() as u64
}

pub(super) fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// `p_Fd` of a follower with `geometry` behind the leader's state `l` (control's formula).
pub(super) fn follower_target(geometry: &wire::Geometry, l: &AgentState) -> [f64; 3] {
    let v = |i: usize| nalgebra::Vector3::new(l.state[i], l.state[i + 1], l.state[i + 2]);
    let sample = control::LeaderSample {
        p: v(0),
        v: v(3),
        a: nalgebra::Vector3::from(l.accel_mps2),
        psi_rad: l.state[8],
        psi_rate_rad_s: l.yaw_rate_rad_s,
        psi_acc_rad_s2: l.yaw_accel_rad_s2,
    };
    control::follower_target(&(*geometry).into(), &sample).p.into()
}

/// The reference of an assignment's scenario (named, or its waypoints) over its duration.
pub(super) fn reference_path_of_assignment(a: &Assignment) -> Option<Vec<[f64; 3]>> {
    let scenario = match &a.reference {
        Some(r) => sim::Scenario::waypoints(&r.points_m, r.cruise_mps).ok()?,
        None => sim::Scenario::named(&a.scenario).ok()?,
    };
    Some(reference_path(&scenario.reference, a.duration_s))
}

/// `reference` sampled over `[0, duration_s]`: every 0.1 s, or coarser to stay within
/// [`MAX_PATH_POINTS`].
#[must_use]
pub fn reference_path(reference: &sim::reference::Reference, duration_s: f64) -> Vec<[f64; 3]> {
    let duration_s =
        if duration_s.is_finite() { duration_s.clamp(0.0, wire::bounds::MAX_DURATION_S) } else { 0.0 };
    let n = ((duration_s / 0.1).ceil() as usize).clamp(1, MAX_PATH_POINTS - 1);
    (0..=n).map(|i| reference.sample(duration_s * i as f64 / n as f64).p.into()).collect()
}

const LEADER_COLOR: Color = Color { r: 0.95, g: 0.45, b: 0.1, a: 1.0 };
const FOLLOWER_COLOR: Color = Color { r: 0.2, g: 0.5, b: 0.95, a: 1.0 };
const IDLE_COLOR: Color = Color { r: 0.6, g: 0.6, b: 0.6, a: 1.0 };
const TARGET_COLOR: Color = Color { r: 0.2, g: 0.85, b: 0.3, a: 0.6 };
const PATH_COLOR: Color = Color { r: 0.95, g: 0.45, b: 0.1, a: 0.5 };

/// A sphere with the agent's id in its own frame, so it moves with `/tf`.
pub(super) fn vehicle_marker(stamp: Time, agent: AgentId, role: Role) -> SceneEntity {
    let color = match role {
        Role::Leader => LEADER_COLOR,
        Role::Follower => FOLLOWER_COLOR,
        Role::Unassigned => IDLE_COLOR,
    };
    let mut e = SceneEntity::new(stamp, &channels::agent_frame(agent), format!("vehicle-{agent}"));
    e.frame_locked = true;
    e.spheres.push(SpherePrimitive {
        pose: Pose::at(Vector3 { x: 0.0, y: 0.0, z: 0.0 }),
        size: Vector3 { x: 0.3, y: 0.3, z: 0.1 },
        color,
    });
    e.texts.push(TextPrimitive {
        pose: Pose::at(Vector3 { x: 0.0, y: 0.0, z: 0.3 }),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color,
        text: format!("{agent} {role:?}"),
    });
    e
}

pub(super) fn target_marker(stamp: Time, agent: AgentId, p: [f64; 3]) -> SceneEntity {
    let mut e = SceneEntity::new(stamp, channels::WORLD_FRAME, format!("target-{agent}"));
    e.spheres.push(SpherePrimitive {
        pose: Pose::at(p.into()),
        size: Vector3 { x: 0.12, y: 0.12, z: 0.12 },
        color: TARGET_COLOR,
    });
    e
}

pub(super) fn reference_line(stamp: Time, path: &[[f64; 3]]) -> SceneEntity {
    let mut e = SceneEntity::new(stamp, channels::WORLD_FRAME, "reference".into());
    e.lines.push(LinePrimitive {
        kind: 0,
        pose: Pose::at(Vector3 { x: 0.0, y: 0.0, z: 0.0 }),
        thickness: 0.03,
        scale_invariant: false,
        points: path.iter().map(|p| Vector3::from(*p)).collect(),
        color: PATH_COLOR,
        colors: [],
        indices: [],
    });
    e
}

/// `swarm.AgentTelemetry` (`schemas::telemetry`).
#[derive(Debug, Serialize)]
pub(super) struct Telemetry {
    pub(super) agent: u32,
    pub(super) mission: u64,
    pub(super) epoch: u64,
    pub(super) seq: u64,
    pub(super) step: u64,
    pub(super) time_s: f64,
    pub(super) role: String,
    pub(super) mode: String,
    pub(super) mode_index: u8,
    pub(super) position_m: Vector3,
    pub(super) velocity_mps: Vector3,
    pub(super) speed_mps: f64,
    pub(super) attitude_rad: Attitude,
    pub(super) thrust_n: f64,
    pub(super) torque_nm: Vector3,
    pub(super) formation_error_m: Option<f64>,
    pub(super) distance_to_leader_m: Option<f64>,
    pub(super) leader_sample_age_ms: Option<u32>,
    pub(super) decode_errors: u64,
    pub(super) missed_deadlines: u64,
    pub(super) rejected_payloads: u64,
    pub(super) dropped_commands: u64,
}

#[derive(Debug, Serialize)]
pub(super) struct Attitude {
    pub(super) roll: f64,
    pub(super) pitch: f64,
    pub(super) yaw: f64,
}

impl Telemetry {
    pub(super) fn of(s: &AgentState, distance_to_leader_m: Option<f64>) -> Self {
        let x = &s.state;
        Self {
            agent: s.agent.get(),
            mission: s.mission,
            epoch: s.epoch,
            seq: s.seq,
            step: s.step,
            time_s: micro(s.time_s),
            role: format!("{:?}", s.role),
            mode: format!("{:?}", s.mode),
            mode_index: s.mode as u8,
            position_m: [x[0], x[1], x[2]].into(),
            velocity_mps: [x[3], x[4], x[5]].into(),
            speed_mps: micro((x[3] * x[3] + x[4] * x[4] + x[5] * x[5]).sqrt()),
            attitude_rad: Attitude { roll: micro(x[6]), pitch: micro(x[7]), yaw: micro(x[8]) },
            thrust_n: micro(s.thrust_n),
            torque_nm: Vector3::nano(s.torque_nm),
            formation_error_m: s.formation_error_m.map(micro),
            distance_to_leader_m: distance_to_leader_m.map(micro),
            leader_sample_age_ms: s.health.leader_age_ms,
            decode_errors: s.health.decode_errors,
            missed_deadlines: s.health.missed_deadlines,
            rejected_payloads: s.health.rejected_payloads,
            dropped_commands: s.health.dropped_commands,
        }
    }
}

/// `swarm.Event` (`schemas::event`).
#[derive(Debug, Serialize)]
pub(super) struct EventJson {
    pub(super) mission: u64,
    pub(super) epoch: u64,
    pub(super) time_s: f64,
    pub(super) kind: String,
    pub(super) text: String,
}
