//! The schema texts: JSON Schemas of the decoded channels (written here after Foxglove's
//! message definitions, only the fields this crate emits described in full) and, for raw
//! channels, each message's section of WIRE.md.

use serde_json::{json, Value};

/// WIRE.md, compiled in: raw channels carry their message's section of it as the schema.
const WIRE_MD: &str = include_str!("../../WIRE.md");

/// The wire messages recorded on raw channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum RawKind {
    AgentState,
    TickAck,
    Assignment,
    ClockTick,
    Event,
    EStop,
    CommandJournal,
}

impl RawKind {
    pub const ALL: [RawKind; 7] = [
        Self::AgentState,
        Self::TickAck,
        Self::Assignment,
        Self::ClockTick,
        Self::Event,
        Self::EStop,
        Self::CommandJournal,
    ];

    /// The message's name in WIRE.md and the schema name's last part.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::AgentState => "AgentState",
            Self::TickAck => "TickAck",
            Self::Assignment => "Assignment",
            Self::ClockTick => "ClockTick",
            Self::Event => "Event",
            Self::EStop => "EStop",
            Self::CommandJournal => "CommandJournal",
        }
    }

    /// `swarm.wire.v{version}.{name}`.
    #[must_use]
    pub fn schema_name(self) -> String {
        format!("swarm.wire.v{}.{}", wire::SCHEMA_VERSION, self.name())
    }

    /// The framing note and the message's WIRE.md section (`### Name ...` up to the next
    /// heading of that level or above).
    #[must_use]
    pub fn schema_text(self) -> String {
        let mut section = String::new();
        let mut inside = false;
        for line in WIRE_MD.lines() {
            if line.starts_with("## ") || line.starts_with("### ") {
                inside = line
                    .strip_prefix("### ")
                    .is_some_and(|h| h.split_whitespace().next() == Some(self.name()));
            }
            if inside {
                section.push_str(line);
                section.push('\n');
            }
        }
        format!(
            "Payload: byte 0 = schema version {}, then the postcard encoding of {} (WIRE.md sections 2-4).\n\n{section}",
            wire::SCHEMA_VERSION,
            self.name()
        )
    }
}

fn number(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn vector3(description: &str) -> Value {
    json!({ "type": "object", "title": "foxglove.Vector3", "description": description,
        "properties": { "x": number("x"), "y": number("y"), "z": number("z") },
        "required": ["x", "y", "z"] })
}

fn quaternion(description: &str) -> Value {
    json!({ "type": "object", "title": "foxglove.Quaternion", "description": description,
        "properties": { "x": number("x"), "y": number("y"), "z": number("z"), "w": number("w") },
        "required": ["x", "y", "z", "w"] })
}

fn time(description: &str) -> Value {
    json!({ "type": "object", "title": "time", "description": description,
        "properties": { "sec": { "type": "integer", "minimum": 0 },
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 } } })
}

fn color() -> Value {
    json!({ "type": "object", "title": "foxglove.Color",
        "properties": { "r": number("red, 0..1"), "g": number("green, 0..1"), "b": number("blue, 0..1"),
            "a": number("alpha, 0..1") },
        "required": ["r", "g", "b", "a"] })
}

fn pose() -> Value {
    json!({ "type": "object", "title": "foxglove.Pose",
        "properties": { "position": vector3("position"), "orientation": quaternion("orientation") },
        "required": ["position", "orientation"] })
}

/// `foxglove.FrameTransforms`.
#[must_use]
pub fn frame_transforms() -> Value {
    json!({
        "title": "foxglove.FrameTransforms",
        "description": "An array of FrameTransform messages",
        "type": "object",
        "properties": { "transforms": { "type": "array", "items": {
            "title": "foxglove.FrameTransform",
            "type": "object",
            "properties": {
                "timestamp": time("Timestamp of transform"),
                "parent_frame_id": { "type": "string" },
                "child_frame_id": { "type": "string" },
                "translation": vector3("child origin in the parent frame, m"),
                "rotation": quaternion("child orientation in the parent frame"),
            },
            "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
        } } },
        "required": ["transforms"],
    })
}

/// `foxglove.SceneUpdate`: spheres, line strips and texts described in full; the other
/// primitive lists are always empty here.
#[must_use]
pub fn scene_update() -> Value {
    let list = |items: Value| json!({ "type": "array", "items": items });
    let sphere = json!({ "title": "foxglove.SpherePrimitive", "type": "object",
        "properties": { "pose": pose(), "size": vector3("diameters, m"), "color": color() },
        "required": ["pose", "size", "color"] });
    let line = json!({ "title": "foxglove.LinePrimitive", "type": "object",
        "properties": {
            "type": { "type": "integer", "description": "0 line strip, 1 line loop, 2 line list" },
            "pose": pose(), "thickness": number("m, or pixels when scale_invariant"),
            "scale_invariant": { "type": "boolean" }, "points": list(vector3("point")),
            "color": color(), "colors": list(color()), "indices": list(json!({ "type": "integer" })) },
        "required": ["type", "pose", "thickness", "scale_invariant", "points", "color", "colors", "indices"] });
    let text = json!({ "title": "foxglove.TextPrimitive", "type": "object",
        "properties": { "pose": pose(), "billboard": { "type": "boolean" }, "font_size": number("font size"),
            "scale_invariant": { "type": "boolean" }, "color": color(), "text": { "type": "string" } },
        "required": ["pose", "billboard", "font_size", "scale_invariant", "color", "text"] });
    let unused = || list(json!({ "type": "object" }));
    json!({
        "title": "foxglove.SceneUpdate",
        "description": "An update to the entities displayed in a 3D scene",
        "type": "object",
        "properties": {
            "deletions": list(json!({ "title": "foxglove.SceneEntityDeletion", "type": "object",
                "properties": { "timestamp": time("deletion time"), "type": { "type": "integer" },
                    "id": { "type": "string" } } })),
            "entities": list(json!({
                "title": "foxglove.SceneEntity",
                "type": "object",
                "properties": {
                    "timestamp": time("Timestamp of the entity"),
                    "frame_id": { "type": "string" },
                    "id": { "type": "string" },
                    "lifetime": { "type": "object", "title": "duration",
                        "properties": { "sec": { "type": "integer" }, "nsec": { "type": "integer" } } },
                    "frame_locked": { "type": "boolean" },
                    "metadata": list(json!({ "type": "object", "properties": {
                        "key": { "type": "string" }, "value": { "type": "string" } } })),
                    "arrows": unused(), "cubes": unused(), "spheres": list(sphere), "cylinders": unused(),
                    "lines": list(line), "triangles": unused(), "texts": list(text), "models": unused(),
                },
            })),
        },
    })
}

/// `swarm.AgentTelemetry`: one agent's state, the fields worth plotting.
#[must_use]
pub fn telemetry() -> Value {
    let opt = |description: &str| json!({ "type": ["number", "null"], "description": description });
    let int = |description: &str| json!({ "type": "integer", "description": description });
    json!({
        "title": "swarm.AgentTelemetry",
        "description": "One AgentState (WIRE.md section 5), decoded, with what follows from the leader's newest state",
        "type": "object",
        "properties": {
            "agent": int("agent id"), "mission": int("mission number"), "epoch": int("assignment epoch"),
            "seq": int("+1 per state of this agent"), "step": int("control step k"),
            "time_s": number("mission time, s"),
            "role": { "type": "string", "enum": ["Leader", "Follower", "Unassigned"] },
            "mode": { "type": "string", "enum": ["Idle", "Waiting", "Flying", "Hold", "Done", "Landing", "Landed"] },
            "mode_index": int("mode as its wire index (0 Idle ... 6 Landed), to plot"),
            "position_m": vector3("world frame, m"),
            "velocity_mps": vector3("world frame, m/s"),
            "speed_mps": number("|v|, m/s"),
            "attitude_rad": { "type": "object", "properties": {
                "roll": number("phi, rad"), "pitch": number("theta, rad"), "yaw": number("psi, rad") } },
            "thrust_n": number("collective thrust applied over the step, N"),
            "torque_nm": vector3("body torque, N m"),
            "formation_error_m": opt("|p_Fd - p_F| for a flying follower, else null"),
            "distance_to_leader_m": opt("|p_L - p_F| to the leader's newest state, null for the leader or before one"),
            "leader_sample_age_ms": opt("age of the newest leader sample the agent holds, null for the leader"),
            "decode_errors": int("since start"), "missed_deadlines": int("since start"),
            "rejected_payloads": int("since start"), "dropped_commands": int("since start"),
        },
        "required": ["agent", "mission", "epoch", "seq", "step", "time_s", "role", "mode", "mode_index",
            "position_m", "velocity_mps", "speed_mps", "attitude_rad", "thrust_n", "torque_nm"],
    })
}

/// `swarm.Event`: one event, its kind as text.
#[must_use]
pub fn event() -> Value {
    json!({
        "title": "swarm.Event",
        "description": "One Event (WIRE.md section 5), decoded",
        "type": "object",
        "properties": {
            "mission": { "type": "integer" }, "epoch": { "type": "integer" },
            "time_s": number("mission time, s (0 before it runs)"),
            "kind": { "type": "string", "description": "the EventKind variant" },
            "text": { "type": "string", "description": "the whole event, readable" },
        },
        "required": ["mission", "epoch", "time_s", "kind", "text"],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_raw_message_has_its_wire_md_section() {
        for kind in RawKind::ALL {
            let text = kind.schema_text();
            let heading = format!("### {}", kind.name());
            assert!(text.contains(&heading), "{kind:?}: {text}");
            assert!(text.contains("| # | field | type"), "{kind:?} has its field table: {text}");
            assert!(!text.contains("\n## "), "{kind:?} stops at the next section");
        }
    }
}
