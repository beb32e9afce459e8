//! Named scenarios (MODEL.md section 7) and the circumstances they are flown in.
//!
//! | name | leader reference | duration | follower geometry `(d, rho, sigma)` |
//! |---|---|---|---|
//! | `path1` | `2cos(pi t/80), 2sin(pi t/80), 1+0.1t`, psi 0 | 160 s | 2, -pi/6, pi/6 |
//! | `path2` | `4cos(pi t/40), 4sin(pi t/40), 1+0.1t`, psi pi/6 | 120 s | 3, 0, pi/6 |
//! | `square` | climb 0.5->1.5 m, 1 m forward, 2 m square, descend | 46 s | 2, pi/12, -pi/2 |
//! | `helix` | 2 turns of a 1 m radius helix 0.5->2 m, 1 m to the origin, descend | 50 s | 2, -pi/12, -pi/2 |
//! | `eight` | climb to 1.5 m, two figure-eights 4 m x 2 m, descend | 52 s | 2, -pi/12, -pi/3 |
//!
//! Followers beyond the first get the first follower's `d` and `rho` and bearings spread
//! evenly around the leader ([`control::formation::spread`]); they start on the spot of that
//! geometry relative to the leader's start, at the first follower's start height.

use crate::reference::{Circle, Reference, Segment};
use control::formation::{spread, Geometry};
use nalgebra::Vector3;
use plant::{Axis, DisturbanceModel, ForcePulse, Sinusoid};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_3, FRAC_PI_6, PI};
use std::fmt;
use std::str::FromStr;

pub const SCENARIOS: [&str; 5] = ["path1", "path2", "square", "helix", "eight"];
/// Name of every scenario built by [`Scenario::through_waypoints`].
pub const WAYPOINTS: &str = "waypoints";
/// The follower geometry of a waypoint scenario when none is given: 2 m behind and to the
/// side of the leader, at its height (path2's geometry with d = 2).
pub const WAYPOINT_GEOMETRY: Geometry = Geometry { d_m: 2.0, rho_rad: 0.0, sigma_rad: FRAC_PI_6 };
pub const CIRCUMSTANCES: [&str; 6] = ["nominal", "disturbed", "plus30", "minus30", "leader-only", "mass20"];

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    #[error("unknown scenario {0:?} (expected one of path1, path2, square, helix, eight)")]
    UnknownScenario(String),
    #[error("unknown circumstance {0:?} (expected one of nominal, disturbed, plus30, minus30, leader-only, mass20)")]
    UnknownCircumstance(String),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: &'static str,
    pub reference: Reference,
    pub leader_start: Vector3<f64>,
    pub follower_start: Vector3<f64>,
    pub geometry: Geometry,
    pub duration_s: f64,
    /// Start times of the x, z and y force pulses of the disturbed circumstances.
    pub pulse_times_s: [f64; 3],
}

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

fn mv(from: Vector3<f64>, to: Vector3<f64>, duration_s: f64) -> Segment {
    Segment::Move { from, to, duration_s }
}

impl Scenario {
    pub fn named(name: &str) -> Result<Self, ScenarioError> {
        let segments = |segments| Reference::Segments { segments, psi_rad: 0.0 };
        let s = match name {
            "path1" => Self {
                name: "path1",
                reference: Reference::Circle(Circle {
                    radius_m: 2.0,
                    omega_rad_s: PI / 80.0,
                    z0_m: 1.0,
                    climb_mps: 0.1,
                    psi_rad: 0.0,
                }),
                leader_start: v(2.0, 0.0, 0.0),
                follower_start: v(0.5, 0.0, 0.0),
                geometry: Geometry { d_m: 2.0, rho_rad: -FRAC_PI_6, sigma_rad: FRAC_PI_6 },
                duration_s: 160.0,
                pulse_times_s: [10.0, 20.0, 30.0],
            },
            "path2" => Self {
                name: "path2",
                reference: Reference::Circle(Circle {
                    radius_m: 4.0,
                    omega_rad_s: PI / 40.0,
                    z0_m: 1.0,
                    climb_mps: 0.1,
                    psi_rad: FRAC_PI_6,
                }),
                leader_start: v(4.0, 0.0, 0.0),
                follower_start: v(1.4, -1.5, 0.0),
                geometry: Geometry { d_m: 3.0, rho_rad: 0.0, sigma_rad: FRAC_PI_6 },
                duration_s: 120.0,
                pulse_times_s: [20.0, 60.0, 100.0],
            },
            "square" => {
                let (a, b, c, d, e, f) = (
                    v(0.0, 0.0, 0.5),
                    v(0.0, 0.0, 1.5),
                    v(1.0, 0.0, 1.5),
                    v(3.0, 0.0, 1.5),
                    v(3.0, 2.0, 1.5),
                    v(1.0, 2.0, 1.5),
                );
                Self::flight_test(
                    "square",
                    segments(vec![
                        Segment::Hold { at: a, duration_s: 2.0 },
                        mv(a, b, 4.0),
                        mv(b, c, 4.0),
                        mv(c, d, 6.0),
                        mv(d, e, 6.0),
                        mv(e, f, 6.0),
                        mv(f, c, 6.0),
                        mv(c, v(1.0, 0.0, 0.6), 6.0),
                        Segment::Hold { at: v(1.0, 0.0, 0.6), duration_s: 6.0 },
                    ]),
                    Geometry { d_m: 2.0, rho_rad: PI / 12.0, sigma_rad: -FRAC_PI_2 },
                )
            }
            "helix" => {
                let (a, top) = (v(1.0, 0.0, 0.5), v(1.0, 0.0, 2.0));
                Self::flight_test(
                    "helix",
                    segments(vec![
                        Segment::Hold { at: a, duration_s: 2.0 },
                        Segment::Helix {
                            center: v(0.0, 0.0, 0.0),
                            radius_m: 1.0,
                            turns: 2.0,
                            start_rad: 0.0,
                            z_from: 0.5,
                            z_to: 2.0,
                            duration_s: 30.0,
                        },
                        mv(top, v(0.0, 0.0, 2.0), 6.0),
                        mv(v(0.0, 0.0, 2.0), v(0.0, 0.0, 0.6), 6.0),
                        Segment::Hold { at: v(0.0, 0.0, 0.6), duration_s: 6.0 },
                    ]),
                    Geometry { d_m: 2.0, rho_rad: -PI / 12.0, sigma_rad: -FRAC_PI_2 },
                )
            }
            "eight" => {
                let (a, b) = (v(0.0, 0.0, 0.5), v(0.0, 0.0, 1.5));
                Self::flight_test(
                    "eight",
                    segments(vec![
                        Segment::Hold { at: a, duration_s: 2.0 },
                        mv(a, b, 4.0),
                        Segment::Eight { center: b, half_width_m: 2.0, loops: 2.0, duration_s: 34.0 },
                        mv(b, v(0.0, 0.0, 0.6), 6.0),
                        Segment::Hold { at: v(0.0, 0.0, 0.6), duration_s: 6.0 },
                    ]),
                    Geometry { d_m: 2.0, rho_rad: -PI / 12.0, sigma_rad: -FRAC_PI_3 },
                )
            }
            other => return Err(ScenarioError::UnknownScenario(other.to_string())),
        };
        Ok(s)
    }

    /// A scenario flying through `points` at `cruise_mps` (see [`Reference::through_waypoints`]):
    /// the leader starts on the first point, followers on their spots at its height.
    pub fn through_waypoints(
        points: &[Vector3<f64>],
        cruise_mps: f64,
        geometry: Geometry,
    ) -> Result<Self, crate::reference::WaypointError> {
        let reference = Reference::through_waypoints(points, cruise_mps, 0.0)?;
        let mut s = Self::flight_test(WAYPOINTS, reference, geometry);
        s.duration_s += 4.0;
        Ok(s)
    }

    /// [`Self::through_waypoints`] from `[x, y, z]` arrays (as the wire carries them), with
    /// [`WAYPOINT_GEOMETRY`].
    pub fn waypoints(
        points_m: &[[f64; 3]],
        cruise_mps: f64,
    ) -> Result<Self, crate::reference::WaypointError> {
        let points: Vec<Vector3<f64>> = points_m.iter().copied().map(Vector3::from).collect();
        Self::through_waypoints(&points, cruise_mps, WAYPOINT_GEOMETRY)
    }

    /// Flight tests start both vehicles at 0.5 m, the follower on its formation spot's x, y.
    fn flight_test(name: &'static str, reference: Reference, geometry: Geometry) -> Self {
        let leader_start = reference.sample(0.0).p;
        let spot = leader_start + geometry.offset();
        let duration_s = reference.natural_duration_s().unwrap_or(60.0);
        Self {
            name,
            reference,
            leader_start,
            follower_start: v(spot[0], spot[1], leader_start[2]),
            geometry,
            duration_s,
            pulse_times_s: [10.0, 20.0, 30.0],
        }
    }

    /// Geometry and start position of each of `n` followers.
    pub fn followers(&self, n: usize) -> Vec<(Geometry, Vector3<f64>)> {
        let psi0 = 0.0;
        spread(&self.geometry, n)
            .into_iter()
            .enumerate()
            .map(|(i, g)| {
                if i == 0 {
                    return (g, self.follower_start);
                }
                let (s, c) = f64::sin_cos(psi0);
                let o = g.offset();
                let spot = self.leader_start + Vector3::new(c * o[0] - s * o[1], s * o[0] + c * o[1], 0.0);
                (g, Vector3::new(spot[0], spot[1], self.follower_start[2]))
            })
            .collect()
    }
}

/// Onsets of the x, z and y pulses of the leader-only case, on every path: MODEL.md section 7
/// (the paper's figures 16-17 use path 2's times for both paths).
pub const LEADER_ONLY_PULSE_TIMES_S: [f64; 3] = [20.0, 60.0, 100.0];
/// Length of every force pulse of the scenarios.
pub const PULSE_DURATION_S: f64 = 0.25;

/// The conditions a scenario is flown in (MODEL.md section 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Circumstance {
    Nominal,
    /// Force pulses and the attitude sinusoid on every vehicle.
    Disturbed,
    /// True mass and inertia 1.3x nominal; controllers keep nominal values.
    Plus30,
    Minus30,
    /// Pulses of 4 N and the attitude sinusoid on the leader only.
    LeaderOnly,
    /// True mass 1.2x nominal on every vehicle (payload).
    Mass20,
}

impl FromStr for Circumstance {
    type Err = ScenarioError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s {
            "nominal" => Self::Nominal,
            "disturbed" => Self::Disturbed,
            "plus30" => Self::Plus30,
            "minus30" => Self::Minus30,
            "leader-only" => Self::LeaderOnly,
            "mass20" => Self::Mass20,
            other => return Err(ScenarioError::UnknownCircumstance(other.to_string())),
        })
    }
}

impl fmt::Display for Circumstance {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Nominal => "nominal",
            Self::Disturbed => "disturbed",
            Self::Plus30 => "plus30",
            Self::Minus30 => "minus30",
            Self::LeaderOnly => "leader-only",
            Self::Mass20 => "mass20",
        })
    }
}

/// How a circumstance changes one vehicle.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct VehicleConditions {
    pub disturbance: DisturbanceModel,
    /// Factor on true mass and inertia.
    pub body_factor: f64,
    /// Factor on true mass only.
    pub mass_factor: f64,
}

impl Circumstance {
    /// Onsets of the x, z and y force pulses in `scenario`, if this circumstance has pulses.
    pub fn pulse_times_s(&self, scenario: &Scenario) -> Option<[f64; 3]> {
        match self {
            Self::Disturbed => Some(scenario.pulse_times_s),
            Self::LeaderOnly => Some(LEADER_ONLY_PULSE_TIMES_S),
            _ => None,
        }
    }

    pub fn for_vehicle(&self, scenario: &Scenario, is_leader: bool) -> VehicleConditions {
        let pulses = |magnitude: f64| {
            let [tx, tz, ty] = self.pulse_times_s(scenario).unwrap_or_default();
            let pulse =
                |axis, start_s, force_n| ForcePulse { axis, start_s, duration_s: PULSE_DURATION_S, force_n };
            vec![pulse(Axis::X, tx, -magnitude), pulse(Axis::Z, tz, magnitude), pulse(Axis::Y, ty, magnitude)]
        };
        let shaken = |magnitude| DisturbanceModel {
            pulses: pulses(magnitude),
            attitude: Some(Sinusoid::paper_attitude()),
            wind: None,
            gusts: None,
        };
        let base = VehicleConditions {
            disturbance: DisturbanceModel::default(),
            body_factor: 1.0,
            mass_factor: 1.0,
        };
        match self {
            Self::Nominal => base,
            Self::Disturbed => VehicleConditions { disturbance: shaken(2.0), ..base },
            Self::Plus30 => VehicleConditions { body_factor: 1.3, ..base },
            Self::Minus30 => VehicleConditions { body_factor: 0.7, ..base },
            Self::LeaderOnly if is_leader => VehicleConditions { disturbance: shaken(4.0), ..base },
            Self::LeaderOnly => base,
            Self::Mass20 => VehicleConditions { mass_factor: 1.2, ..base },
        }
    }

    /// Whether the circumstance adds disturbance signals (so an L2 gain can be measured).
    pub fn has_disturbance_signal(&self) -> bool {
        matches!(self, Self::Disturbed | Self::LeaderOnly)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_parses_and_unknown_names_are_errors() {
        for n in SCENARIOS {
            assert_eq!(Scenario::named(n).expect("known").name, n);
        }
        for c in CIRCUMSTANCES {
            assert_eq!(c.parse::<Circumstance>().expect("known").to_string(), c);
        }
        assert!(Scenario::named("path3").is_err());
        assert!("windy".parse::<Circumstance>().is_err());
    }

    #[test]
    fn leader_only_pulses_at_20_60_100_s_on_both_paths_disturbed_at_each_paths_own() {
        let starts = |c: Circumstance, path: &str, leader: bool| -> Vec<f64> {
            let scenario = Scenario::named(path).expect("known");
            c.for_vehicle(&scenario, leader).disturbance.pulses.iter().map(|p| p.start_s).collect()
        };
        for path in ["path1", "path2"] {
            assert_eq!(starts(Circumstance::LeaderOnly, path, true), [20.0, 60.0, 100.0], "{path}");
            assert!(starts(Circumstance::LeaderOnly, path, false).is_empty(), "{path}: followers unpulsed");
        }
        assert_eq!(starts(Circumstance::Disturbed, "path1", false), [10.0, 20.0, 30.0]);
        assert_eq!(starts(Circumstance::Disturbed, "path2", true), [20.0, 60.0, 100.0]);
        assert!(starts(Circumstance::Plus30, "path1", true).is_empty());
    }

    #[test]
    fn extra_followers_start_apart() {
        let s = Scenario::named("path1").expect("known");
        let f = s.followers(5);
        for i in 0..f.len() {
            assert!((f[i].1 - s.leader_start).norm() > 1.0);
            for j in i + 1..f.len() {
                assert!((f[i].1 - f[j].1).norm() > 1.0, "{i} {j}");
            }
        }
    }
}
