//! The parameters a campaign can sample, each with the range it is bounded to where it enters
//! (a distribution reaching outside is refused before anything runs), and how a drawn set of
//! values becomes one world.

use crate::mission::{VehicleWorld, World};
use nalgebra::Vector3;
use plant::{Axis, DisturbanceModel, ForcePulse, Gusts, Sinusoid, VehicleParams, Wind};

pub struct ParamInfo {
    pub name: &'static str,
    pub min: f64,
    pub max: f64,
    /// Drawn values are rounded to the nearest integer.
    pub integer: bool,
    pub doc: &'static str,
}

const fn p(name: &'static str, min: f64, max: f64, doc: &'static str) -> ParamInfo {
    ParamInfo { name, min, max, integer: false, doc }
}

/// Every sampleable parameter. Body factors scale the *true* vehicle (shared by every vehicle:
/// one airframe type, mis-modelled); the controllers keep Table I.
pub const PARAMS: [ParamInfo; 31] = [
    p("mass_factor", 0.2, 5.0, "true mass / nominal"),
    p("inertia_x_factor", 0.2, 5.0, "true Jx / nominal"),
    p("inertia_y_factor", 0.2, 5.0, "true Jy / nominal"),
    p("inertia_z_factor", 0.2, 5.0, "true Jz / nominal"),
    p("kf_factor", 0.2, 5.0, "true rotor thrust coefficient / nominal"),
    p("kd_factor", 0.2, 5.0, "true rotor drag coefficient / nominal"),
    p("pulse_x_force_n", -20.0, 20.0, "force of the x pulse [N] (no x pulse unless given)"),
    p("pulse_y_force_n", -20.0, 20.0, "force of the y pulse [N]"),
    p("pulse_z_force_n", -20.0, 20.0, "force of the z pulse [N]"),
    p("pulse_x_start_s", 0.0, 1e5, "onset of the x pulse [s] (default: the scenario's)"),
    p("pulse_y_start_s", 0.0, 1e5, "onset of the y pulse [s]"),
    p("pulse_z_start_s", 0.0, 1e5, "onset of the z pulse [s]"),
    p("pulse_duration_s", 0.001, 10.0, "length of every pulse [s] (default 0.25)"),
    p("wind_x_n", -5.0, 5.0, "constant wind force on x [N], every vehicle"),
    p("wind_y_n", -5.0, 5.0, "constant wind force on y [N]"),
    p("wind_z_n", -5.0, 5.0, "constant wind force on z [N]"),
    p("gust_x_n", 0.0, 5.0, "largest gust force on x [N] (plant::Gusts, every vehicle its own stream)"),
    p("gust_y_n", 0.0, 5.0, "largest gust force on y [N]"),
    p("gust_z_n", 0.0, 5.0, "largest gust force on z [N]"),
    p("gust_period_s", 0.01, 60.0, "time between independent gust knots [s] (default 1)"),
    p("attitude_scale", 0.0, 10.0, "factor on the paper's attitude sinusoid (default 0: off)"),
    p("offset_x_m", -5.0, 5.0, "every follower's start offset on x [m]"),
    p("offset_y_m", -5.0, 5.0, "every follower's start offset on y [m]"),
    p("offset_z_m", 0.0, 5.0, "every follower's start offset on z [m] (up: the ground is z = 0)"),
    ParamInfo { integer: true, ..p("delay_steps", 0.0, 1e5, "leader -> follower delay [steps]") },
    ParamInfo { integer: true, ..p("exchange_every_steps", 1.0, 1e5, "leader publishing period [steps]") },
    p("gamma", 1.0, 100.0, "H-infinity attenuation level (gains redesigned by Theorem 2)"),
    p("w1", 1e-6, 1e4, "weight W1 on every axis"),
    p("w2", 1e-6, 1e4, "weight W2 on every axis"),
    p("w3", 1e-6, 1e4, "weight W3 on every axis"),
    p("w4", 1e-6, 1e4, "weight W4 on every axis"),
];

pub fn index(name: &str) -> Option<usize> {
    PARAMS.iter().position(|p| p.name == name)
}

/// Which vehicles the force pulses hit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PulsesOn {
    All,
    Leader,
}

/// One sample's values, indexed like [`PARAMS`]; `None` where the campaign does not sample
/// the parameter (its default applies).
pub struct Values(pub [Option<f64>; PARAMS.len()]);

impl Values {
    pub fn get(&self, name: &str) -> Option<f64> {
        index(name).and_then(|i| self.0[i])
    }

    fn or(&self, name: &str, default: f64) -> f64 {
        self.get(name).unwrap_or(default)
    }

    /// The world of these values: `pulse_times_s` are the scenario's x, z, y pulse onsets,
    /// `gust_seed` the sample's own gust stream (each vehicle derives its own from it).
    pub fn world(
        &self,
        nominal: &VehicleParams,
        vehicles: usize,
        pulse_times_s: [f64; 3],
        on: PulsesOn,
        gust_seed: u64,
    ) -> World {
        let truth = VehicleParams {
            mass_kg: nominal.mass_kg * self.or("mass_factor", 1.0),
            inertia_kg_m2: nominal.inertia_kg_m2.component_mul(&Vector3::new(
                self.or("inertia_x_factor", 1.0),
                self.or("inertia_y_factor", 1.0),
                self.or("inertia_z_factor", 1.0),
            )),
            kf_n_s2: nominal.kf_n_s2 * self.or("kf_factor", 1.0),
            kd_nm_s2: nominal.kd_nm_s2 * self.or("kd_factor", 1.0),
            ..*nominal
        };
        let [tx, tz, ty] = pulse_times_s;
        // The circumstances' order (x, z, y), so a world restating one equals it.
        let duration_s = self.or("pulse_duration_s", crate::scenario::PULSE_DURATION_S);
        let pulses: Vec<ForcePulse> = [(Axis::X, "x", tx), (Axis::Z, "z", tz), (Axis::Y, "y", ty)]
            .into_iter()
            .filter_map(|(axis, a, t)| {
                let force_n = self.get(&format!("pulse_{a}_force_n"))?;
                let start_s = self.or(&format!("pulse_{a}_start_s"), t);
                Some(ForcePulse { axis, start_s, duration_s, force_n })
            })
            .collect();
        let force_n = [self.or("wind_x_n", 0.0), self.or("wind_y_n", 0.0), self.or("wind_z_n", 0.0)];
        let wind = force_n.iter().any(|a| *a != 0.0).then_some(Wind::Constant { force_n });
        let amplitude_n = [self.or("gust_x_n", 0.0), self.or("gust_y_n", 0.0), self.or("gust_z_n", 0.0)];
        let gusts = amplitude_n.iter().any(|a| *a != 0.0).then_some(Gusts {
            amplitude_n,
            period_s: self.or("gust_period_s", 1.0),
            seed: gust_seed,
        });
        let scale = self.or("attitude_scale", 0.0);
        let attitude = (scale != 0.0).then(|| {
            let s = Sinusoid::paper_attitude();
            Sinusoid {
                offset: s.offset * scale,
                terms: s.terms.iter().map(|(a, w)| (a * scale, *w)).collect(),
            }
        });
        let offset =
            Vector3::new(self.or("offset_x_m", 0.0), self.or("offset_y_m", 0.0), self.or("offset_z_m", 0.0));
        World {
            vehicles: (0..vehicles)
                .map(|i| VehicleWorld {
                    truth,
                    disturbance: DisturbanceModel {
                        pulses: if i == 0 || on == PulsesOn::All { pulses.clone() } else { Vec::new() },
                        attitude: attitude.clone(),
                        wind: wind.clone(),
                        gusts: gusts.map(|g| g.for_vehicle(i)),
                    },
                    start_offset_m: if i == 0 { Vector3::zeros() } else { offset },
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_ranges_ordered() {
        for (i, a) in PARAMS.iter().enumerate() {
            assert!(a.min < a.max, "{}", a.name);
            assert!(PARAMS[i + 1..].iter().all(|b| b.name != a.name), "{}", a.name);
        }
    }

    #[test]
    fn unsampled_values_fly_the_nominal_world() {
        let none = Values([None; PARAMS.len()]);
        let w = none.world(&VehicleParams::TABLE_I, 2, [10.0, 20.0, 30.0], PulsesOn::All, 0);
        assert_eq!(w.vehicles.len(), 2);
        for v in &w.vehicles {
            assert_eq!(v.truth, VehicleParams::TABLE_I);
            assert!(v.disturbance.is_none());
            assert_eq!(v.start_offset_m, Vector3::zeros());
        }
    }

    #[test]
    fn values_reach_the_vehicles_they_name() {
        let mut v = Values([None; PARAMS.len()]);
        for (name, x) in
            [("mass_factor", 1.3), ("pulse_z_force_n", 2.0), ("gust_y_n", 0.5), ("offset_z_m", 0.2)]
        {
            v.0[index(name).expect("known")] = Some(x);
        }
        let w = v.world(&VehicleParams::TABLE_I, 3, [10.0, 20.0, 30.0], PulsesOn::Leader, 7);
        assert_eq!(w.vehicles[0].truth.mass_kg, 0.5 * 1.3);
        assert_eq!(
            w.vehicles[0].disturbance.pulses,
            vec![ForcePulse { axis: Axis::Z, start_s: 20.0, duration_s: 0.25, force_n: 2.0 }]
        );
        assert!(w.vehicles[2].disturbance.pulses.is_empty(), "pulses on the leader only");
        let gusts = |v: usize| w.vehicles[v].disturbance.gusts.expect("gusts");
        assert_eq!(gusts(1).amplitude_n, [0.0, 0.5, 0.0]);
        assert_ne!(gusts(1).seed, gusts(2).seed, "every vehicle its own gusts");
        assert_eq!(w.vehicles[0].start_offset_m, Vector3::zeros());
        assert_eq!(w.vehicles[2].start_offset_m, Vector3::new(0.0, 0.0, 0.2));
    }
}
