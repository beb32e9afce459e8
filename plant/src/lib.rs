//! The quadrotor plant: pure, synchronous, deterministic.
//!
//! # Layout
//! - [`params`]: Table I parameters and the rotor coefficients of MODEL.md section 1.
//! - [`state`]: the 12-float vehicle state and its derivative.
//! - [`trig`]: `sin_cos` and `asin` in pure Rust, branch-free: the flight core's trig, the same
//!   bits in the scalar step and in the batched core's vectorised lanes.
//! - [`rotation`]: `R(zeta)` (ZYX, body to world) and the heading frame `Rz(psi)` with derivatives.
//! - [`mixer`]: plus-configuration rotor mixer; turns a thrust/torque command into what the
//!   rotors can actually apply, and the rotor residual `Omega_r`.
//! - [`dynamics`]: the equations of motion and one classical RK4 step.
//! - [`disturbance`]: force pulses, attitude sinusoid, wind, and scheduled parameter changes.
//! - [`ground`]: ground contact at z = 0 (a landed or falling vehicle rests there).
//! - [`vehicle`]: a vehicle = true parameters + state, stepped with a held command.
//!
//! Units: SI everywhere, angles in radians; world frame z up.

pub mod disturbance;
pub mod dynamics;
pub mod ground;
pub mod mixer;
pub mod params;
pub mod rotation;
pub mod state;
pub mod trig;
pub mod vehicle;

pub use disturbance::{Axis, Disturbance, DisturbanceModel, ForcePulse, Gusts, Sinusoid, Wind};
pub use dynamics::{derivative, derivative_with, gyroscopic_torque, rk4_step, rk4_step_with, EulerTrig};
pub use ground::GROUND_Z_M;
pub use mixer::{mix, Actuation, Command};
pub use params::VehicleParams;
pub use state::{State, StateDot};
pub use vehicle::{MassChange, StepRecord, Vehicle};

/// Unit vector `e = [0, 0, 1]` (world up).
pub const E3: nalgebra::Vector3<f64> = nalgebra::Vector3::new(0.0, 0.0, 1.0);
