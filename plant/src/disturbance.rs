//! Disturbance models: what the environment adds to the equations of motion.
//!
//! All are sampled at `t_k = k dt` and held over the step (MODEL.md section 2). A pulse of length
//! `T` starting at `t_on` covers steps `round(t_on/dt) <= k < round((t_on+T)/dt)`, so its
//! extent does not depend on floating-point accumulation of time.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Force [N, world frame] and torque [N m, body axes of `eta`] added to the dynamics.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Disturbance {
    pub force_n: Vector3<f64>,
    pub torque_nm: Vector3<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// A rectangular force pulse on one world axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForcePulse {
    pub axis: Axis,
    pub start_s: f64,
    #[serde(default = "default_pulse_s")]
    pub duration_s: f64,
    pub force_n: f64,
}

fn default_pulse_s() -> f64 {
    0.25
}

impl ForcePulse {
    /// The half-open range of steps the pulse covers at step length `dt_s`.
    pub fn steps(&self, dt_s: f64) -> (u64, u64) {
        let on = (self.start_s / dt_s).round().max(0.0) as u64;
        let off = ((self.start_s + self.duration_s) / dt_s).round().max(0.0) as u64;
        (on, off)
    }
}

/// `offset + sum_i amplitude_i sin(omega_i t)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sinusoid {
    pub offset: f64,
    /// `(amplitude, angular frequency [rad/s])` pairs.
    pub terms: Vec<(f64, f64)>,
}

impl Sinusoid {
    /// The paper's attitude disturbance, `0.01 + 0.01 sin(0.024 pi t) + 0.05 sin(1.32 pi t)` N m.
    pub fn paper_attitude() -> Self {
        use std::f64::consts::PI;
        Self { offset: 0.01, terms: vec![(0.01, 0.024 * PI), (0.05, 1.32 * PI)] }
    }

    pub fn at(&self, t_s: f64) -> f64 {
        self.terms.iter().fold(self.offset, |acc, (a, w)| acc + a * (w * t_s).sin())
    }
}

/// A wind force on the whole vehicle, world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Wind {
    Constant {
        force_n: [f64; 3],
    },
    /// `mean + amplitude sin(omega t)` per axis.
    Gust {
        mean_n: [f64; 3],
        amplitude_n: [f64; 3],
        omega_rad_s: f64,
    },
}

impl Wind {
    pub fn at(&self, t_s: f64) -> Vector3<f64> {
        match self {
            Wind::Constant { force_n } => Vector3::from(*force_n),
            Wind::Gust { mean_n, amplitude_n, omega_rad_s } => {
                Vector3::from(*mean_n) + Vector3::from(*amplitude_n) * (omega_rad_s * t_s).sin()
            }
        }
    }
}

/// Everything that disturbs one vehicle during a run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceModel {
    #[serde(default)]
    pub pulses: Vec<ForcePulse>,
    /// Applied to all three rotational axes (`d_phi = d_theta = d_psi`), as in the paper.
    #[serde(default)]
    pub attitude: Option<Sinusoid>,
    #[serde(default)]
    pub wind: Option<Wind>,
}

impl DisturbanceModel {
    pub fn is_none(&self) -> bool {
        self.pulses.is_empty() && self.attitude.is_none() && self.wind.is_none()
    }

    /// The disturbance held over step `k`.
    pub fn sample(&self, k: u64, dt_s: f64) -> Disturbance {
        let t = k as f64 * dt_s;
        let mut force = self.wind.as_ref().map_or_else(Vector3::zeros, |w| w.at(t));
        for pulse in &self.pulses {
            let (on, off) = pulse.steps(dt_s);
            if (on..off).contains(&k) {
                force[pulse.axis.index()] += pulse.force_n;
            }
        }
        let torque = self.attitude.as_ref().map_or_else(Vector3::zeros, |s| Vector3::repeat(s.at(t)));
        Disturbance { force_n: force, torque_nm: torque }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulse_covers_exactly_250_steps_at_1_khz() {
        let model = DisturbanceModel {
            pulses: vec![ForcePulse { axis: Axis::X, start_s: 10.0, duration_s: 0.25, force_n: -2.0 }],
            ..Default::default()
        };
        let active: Vec<u64> = (0..20_000).filter(|k| model.sample(*k, 1e-3).force_n[0] != 0.0).collect();
        assert_eq!(active.len(), 250);
        assert_eq!((active[0], *active.last().unwrap_or(&0)), (10_000, 10_249));
        assert_eq!(model.sample(10_000, 1e-3).force_n, Vector3::new(-2.0, 0.0, 0.0));
    }

    #[test]
    fn paper_attitude_sinusoid_values() {
        let s = Sinusoid::paper_attitude();
        assert_eq!(s.at(0.0), 0.01);
        let t = 0.5;
        let want = 0.01
            + 0.01 * (0.024 * std::f64::consts::PI * t).sin()
            + 0.05 * (1.32 * std::f64::consts::PI * t).sin();
        assert_eq!(s.at(t), want);
    }

    #[test]
    fn gust_varies_with_time() {
        let w = Wind::Gust { mean_n: [0.1, 0.0, 0.0], amplitude_n: [0.0, 0.2, 0.0], omega_rad_s: 1.0 };
        assert_eq!(w.at(0.0), Vector3::new(0.1, 0.0, 0.0));
        assert!((w.at(std::f64::consts::FRAC_PI_2)[1] - 0.2).abs() < 1e-15);
    }
}
