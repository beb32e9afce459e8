//! A simulated vehicle: its true parameters, its state, and the rotor residual it carries from
//! one step to the next.

use crate::{mix, rk4_step_with, Actuation, Command, Disturbance, EulerTrig, State, StateDot, VehicleParams};
use serde::{Deserialize, Serialize};

/// A change of the true mass at a given time (payload picked up or dropped).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassChange {
    pub at_s: f64,
    pub factor: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Vehicle {
    /// True parameters used by the dynamics (may differ from the controller's nominal ones).
    pub params: VehicleParams,
    pub state: State,
    /// The last applied actuation; its `Omega_r` is what the rotors spin at now, which the
    /// attitude law needs to cancel the gyroscopic torque.
    pub last: Actuation,
    mass_change: Option<(u64, f64)>,
}

/// What one step did, for logging and metrics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    pub applied: Actuation,
    /// Derivative at the start of the step: `v'` is the true acceleration at `t_k`.
    pub derivative: StateDot,
}

impl Vehicle {
    pub fn new(params: VehicleParams, state: State) -> Self {
        Self { params, state, last: Actuation::default(), mass_change: None }
    }

    /// Schedules a mass change, resolved to the step `round(at_s / dt_s)`.
    #[must_use]
    pub fn with_mass_change(mut self, change: MassChange, dt_s: f64) -> Self {
        self.mass_change = Some(((change.at_s / dt_s).round().max(0.0) as u64, change.factor));
        self
    }

    /// Applies `cmd` through the mixer and advances the state by `dt_s`, on the ground at most
    /// ([`crate::ground`]). `k` is the step index,
    /// used only for scheduled parameter changes.
    pub fn step(&mut self, k: u64, cmd: &Command, dist: &Disturbance, dt_s: f64) -> StepRecord {
        let trig = EulerTrig::of(&self.state.zeta);
        self.step_with(k, &trig, cmd, dist, dt_s)
    }

    /// [`Vehicle::step`] with the trig of the current attitude supplied.
    pub fn step_with(
        &mut self,
        k: u64,
        trig: &EulerTrig,
        cmd: &Command,
        dist: &Disturbance,
        dt_s: f64,
    ) -> StepRecord {
        if let Some((at, factor)) = self.mass_change {
            if k == at {
                self.params = self.params.with_mass_factor(factor);
                self.mass_change = None;
            }
        }
        let applied = mix(cmd, &self.params);
        let (mut next, derivative) = rk4_step_with(&self.state, trig, &applied, dist, &self.params, dt_s);
        crate::ground::contact(&mut next, &applied, &self.params);
        self.state = next;
        self.last = applied;
        StepRecord { applied, derivative }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn mass_change_happens_at_its_step() {
        let p = VehicleParams::TABLE_I;
        let mut v =
            Vehicle::new(p, State::default()).with_mass_change(MassChange { at_s: 0.002, factor: 1.2 }, 1e-3);
        let cmd = Command { thrust_n: p.hover_thrust_n(), torque_nm: Vector3::zeros() };
        v.step(0, &cmd, &Disturbance::default(), 1e-3);
        v.step(1, &cmd, &Disturbance::default(), 1e-3);
        assert_eq!(v.params.mass_kg, 0.5);
        let rec = v.step(2, &cmd, &Disturbance::default(), 1e-3);
        assert!((v.params.mass_kg - 0.6).abs() < 1e-15);
        assert!(rec.derivative.v[2] < 0.0, "heavier vehicle at hover thrust sinks");
    }
}
