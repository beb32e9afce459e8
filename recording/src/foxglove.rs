//! The JSON messages of the decoded channels, field for field as `schemas` describes them.
//! Every list Foxglove's schema has is written (empty when unused), so readers that expect
//! them all find them.
//!
//! Numbers are rounded to what they mean ([`micro`], [`nano`]): lengths to 1 um, velocities to
//! 1 um/s, angles to 1 urad, quaternion parts and seconds to 1e-6, forces to 1 uN, torques (a
//! few mN m) to 1 nN m. A double printed in full has 17 digits, most of them noise that no
//! compressor shrinks; rounded, it prints with at most 6 (9) decimals. The raw channels keep
//! every bit.

use serde::Serialize;

/// `x` rounded to 1e-6 (printed with at most 6 decimals: `n / 1e6` is the double nearest that
/// decimal). Non-finite values stay as they are.
#[must_use]
pub fn micro(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

/// `x` rounded to 1e-9.
#[must_use]
pub fn nano(x: f64) -> f64 {
    (x * 1e9).round() / 1e9
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Time {
    pub sec: u64,
    pub nsec: u32,
}

impl Time {
    #[must_use]
    pub fn from_ns(ns: u64) -> Self {
        Self { sec: ns / 1_000_000_000, nsec: (ns % 1_000_000_000) as u32 }
    }
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// A position or velocity: rounded to 1e-6.
impl From<[f64; 3]> for Vector3 {
    fn from([x, y, z]: [f64; 3]) -> Self {
        Self { x: micro(x), y: micro(y), z: micro(z) }
    }
}

impl Vector3 {
    /// A torque: rounded to 1e-9.
    #[must_use]
    pub fn nano([x, y, z]: [f64; 3]) -> Self {
        Self { x: nano(x), y: nano(y), z: nano(z) }
    }
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quaternion {
    pub const IDENTITY: Self = Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 };

    /// The rotation `R = Rz(psi) Ry(theta) Rx(phi)` (body to world, docs/MODEL.md).
    #[must_use]
    pub fn from_zyx_euler(phi_rad: f64, theta_rad: f64, psi_rad: f64) -> Self {
        let q = nalgebra::UnitQuaternion::from_euler_angles(phi_rad, theta_rad, psi_rad);
        Self { x: micro(q.i), y: micro(q.j), z: micro(q.k), w: micro(q.w) }
    }
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Color {
    pub r: f64,
    pub g: f64,
    pub b: f64,
    pub a: f64,
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

impl Pose {
    #[must_use]
    pub fn at(position: Vector3) -> Self {
        Self { position, orientation: Quaternion::IDENTITY }
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FrameTransform {
    pub timestamp: Time,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: Vector3,
    pub rotation: Quaternion,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FrameTransforms {
    pub transforms: Vec<FrameTransform>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SpherePrimitive {
    pub pose: Pose,
    pub size: Vector3,
    pub color: Color,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LinePrimitive {
    /// 0: line strip.
    #[serde(rename = "type")]
    pub kind: u8,
    pub pose: Pose,
    pub thickness: f64,
    pub scale_invariant: bool,
    pub points: Vec<Vector3>,
    pub color: Color,
    pub colors: [Color; 0],
    pub indices: [u32; 0],
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TextPrimitive {
    pub pose: Pose,
    pub billboard: bool,
    pub font_size: f64,
    pub scale_invariant: bool,
    pub color: Color,
    pub text: String,
}

#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct Duration {
    pub sec: i64,
    pub nsec: u32,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct KeyValuePair {
    pub key: String,
    pub value: String,
}

/// A primitive list this crate never fills.
type Unused = [(); 0];

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SceneEntity {
    pub timestamp: Time,
    pub frame_id: String,
    pub id: String,
    /// Zero: until replaced.
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub metadata: Vec<KeyValuePair>,
    pub arrows: Unused,
    pub cubes: Unused,
    pub spheres: Vec<SpherePrimitive>,
    pub cylinders: Unused,
    pub lines: Vec<LinePrimitive>,
    pub triangles: Unused,
    pub texts: Vec<TextPrimitive>,
    pub models: Unused,
}

impl SceneEntity {
    /// An entity with no primitives yet, shown until replaced.
    #[must_use]
    pub fn new(timestamp: Time, frame_id: &str, id: String) -> Self {
        Self {
            timestamp,
            frame_id: frame_id.to_owned(),
            id,
            lifetime: Duration { sec: 0, nsec: 0 },
            frame_locked: false,
            metadata: Vec::new(),
            arrows: [],
            cubes: [],
            spheres: Vec::new(),
            cylinders: [],
            lines: Vec::new(),
            triangles: [],
            texts: Vec::new(),
            models: [],
        }
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SceneUpdate {
    pub deletions: Unused,
    pub entities: Vec<SceneEntity>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn the_quaternion_rotates_like_the_zyx_matrix() {
        let (phi, theta, psi) = (0.3, -0.2, 1.1);
        let q = Quaternion::from_zyx_euler(phi, theta, psi);
        let unit = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z));
        let r = nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), psi)
            * nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::y_axis(), theta)
            * nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::x_axis(), phi);
        let v = nalgebra::Vector3::new(0.4, -1.0, 2.0);
        assert_relative_eq!(unit * v, r * v, epsilon = 1e-5);
    }

    #[test]
    fn rounded_numbers_print_with_few_decimals() {
        let text = |v: f64| serde_json::to_string(&v).expect("a number");
        assert_eq!(text(micro(0.1 + 0.2)), "0.3");
        assert_eq!(text(micro(-12.345_678_9)), "-12.345679");
        assert_eq!(text(micro(1.0 / 3.0)), "0.333333");
        assert_eq!(text(nano(1e-3 / 3.0)), "0.000333333");
        let v = Vector3::from([std::f64::consts::PI, 1e-9, 2.5]);
        assert_eq!(serde_json::to_string(&v).expect("json"), r#"{"x":3.141593,"y":0.0,"z":2.5}"#);
    }

    #[test]
    fn unused_lists_are_written_as_empty_arrays() {
        let entity = SceneEntity::new(Time::from_ns(1_500_000_000), "world", "x".into());
        let text = serde_json::to_string(&entity).expect("serialises");
        assert!(text.contains(r#""arrows":[]"#) && text.contains(r#""models":[]"#), "{text}");
        assert!(text.contains(r#""timestamp":{"sec":1,"nsec":500000000}"#), "{text}");
    }
}
