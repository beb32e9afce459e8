//! Ground contact at `z = 0`: the vehicle cannot sink below the ground, and one that touches
//! down without the thrust to lift off rests there (level, still), which is what a landed or
//! rotor-cut vehicle does.
//!
//! Applied after the integration step, so a flight that never reaches `z < 0` is bit for bit
//! what it was without the ground. The contact is inelastic and its friction stops sliding:
//! enough for landing and falling, no model of legs, bouncing or tipping over.

use crate::{Actuation, State, VehicleParams};

/// Height of the ground (m, world frame, z up).
pub const GROUND_Z_M: f64 = 0.0;

/// Puts `state` back on the ground if the step took it below. Returns whether it touched.
///
/// Touching with less thrust than the vehicle's weight (`applied`, `params`): it rests, level
/// at its heading, with every velocity and rate zero. With more thrust it is taking off: only
/// the height and a downward speed are clipped.
pub fn contact(state: &mut State, applied: &Actuation, params: &VehicleParams) -> bool {
    if state.p[2] >= GROUND_Z_M {
        return false;
    }
    state.p[2] = GROUND_Z_M;
    if applied.thrust_n < params.hover_thrust_n() {
        state.v.fill(0.0);
        state.zeta[0] = 0.0;
        state.zeta[1] = 0.0;
        state.eta.fill(0.0);
    } else if state.v[2] < 0.0 {
        state.v[2] = 0.0;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Command, Disturbance, Vehicle};
    use nalgebra::Vector3;

    fn idle() -> Command {
        Command { thrust_n: 0.0, torque_nm: Vector3::zeros() }
    }

    #[test]
    fn a_falling_vehicle_comes_to_rest_on_the_ground() {
        let mut v = Vehicle::new(VehicleParams::TABLE_I, State::at_rest(Vector3::new(1.0, 2.0, 0.5), 0.3));
        v.state.v = Vector3::new(0.4, 0.0, 0.0);
        for k in 0..2000 {
            v.step(k, &idle(), &Disturbance::default(), 1e-3);
            assert!(v.state.p[2] >= 0.0, "below the ground at step {k}");
        }
        assert_eq!(v.state.p[2], 0.0);
        assert_eq!(v.state.v, Vector3::zeros(), "rests");
        assert_eq!(v.state.zeta, Vector3::new(0.0, 0.0, 0.3), "level at its heading");
    }

    #[test]
    fn a_vehicle_with_enough_thrust_lifts_off() {
        let p = VehicleParams::TABLE_I;
        let mut v = Vehicle::new(p, State::at_rest(Vector3::zeros(), 0.0));
        let up = Command { thrust_n: 1.2 * p.hover_thrust_n(), torque_nm: Vector3::zeros() };
        for k in 0..100 {
            v.step(k, &up, &Disturbance::default(), 1e-3);
        }
        assert!(v.state.p[2] > 0.0 && v.state.v[2] > 0.0);
    }

    #[test]
    fn above_the_ground_nothing_changes() {
        let p = VehicleParams::TABLE_I;
        let mut s = State::at_rest(Vector3::new(0.0, 0.0, 1e-9), 0.0);
        s.v = Vector3::new(1.0, 0.0, -1.0);
        let before = s;
        assert!(!contact(&mut s, &Actuation::default(), &p));
        assert_eq!(s, before);
    }
}
