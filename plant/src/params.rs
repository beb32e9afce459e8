//! Vehicle parameters (Table I of the paper plus the rotor coefficients fixed by MODEL.md section 1).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Physical parameters of one quadrotor. The plant uses the *true* values; controllers keep
/// their own nominal copy, so model error is a difference between the two.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VehicleParams {
    pub mass_kg: f64,
    /// Diagonal of `J` in the body frame: `[Jx, Jy, Jz]`.
    pub inertia_kg_m2: Vector3<f64>,
    pub gravity_mps2: f64,
    pub arm_m: f64,
    pub rotor_inertia_kg_m2: f64,
    /// Thrust coefficient: rotor force = `kf w^2`.
    pub kf_n_s2: f64,
    /// Drag-torque coefficient: rotor torque = `kd w^2`.
    pub kd_nm_s2: f64,
}

impl VehicleParams {
    /// Table I, with `kf`, `kd` from MODEL.md section 1.
    pub const TABLE_I: Self = Self {
        mass_kg: 0.5,
        inertia_kg_m2: Vector3::new(4.4e-3, 4.4e-3, 8.8e-3),
        gravity_mps2: 9.81,
        arm_m: 0.17,
        rotor_inertia_kg_m2: 4.4e-5,
        kf_n_s2: 2.98e-6,
        kd_nm_s2: 1.14e-7,
    };

    /// The same vehicle with mass and all three moments of inertia scaled by `factor`
    /// (the +-30 % circumstances).
    #[must_use]
    pub fn scaled(&self, factor: f64) -> Self {
        Self { mass_kg: self.mass_kg * factor, inertia_kg_m2: self.inertia_kg_m2 * factor, ..*self }
    }

    /// The same vehicle with only the mass scaled (payload change).
    #[must_use]
    pub fn with_mass_factor(&self, factor: f64) -> Self {
        Self { mass_kg: self.mass_kg * factor, ..*self }
    }

    /// Thrust that holds hover, `m g`.
    pub fn hover_thrust_n(&self) -> f64 {
        self.mass_kg * self.gravity_mps2
    }
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self::TABLE_I
    }
}
