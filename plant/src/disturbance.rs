//! Disturbance models: what the environment adds to the equations of motion.
//!
//! All are sampled at `t_k = k dt` and held over the step (MODEL.md section 2). A pulse of length
//! `T` starting at `t_on` covers steps `round(t_on/dt) <= k < round((t_on+T)/dt)`, so its
//! extent does not depend on floating-point accumulation of time. Gusts ([`Gusts`]) are a
//! function of the step index and a seed alone, for the same reason: a sample is the same in
//! any run, on any thread or machine, and needs no state.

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

/// Gusts: a smooth random force on every world axis (MODEL.md section 7, "Wind and gusts").
///
/// Every `period_s` (a knot) each axis draws an independent value uniform in
/// `[-amplitude_n, amplitude_n]` from a counter-based generator of `(seed, knot, axis)`; between
/// knots the force follows the smoothstep `3u^2 - 2u^3` from one knot's value to the next, so
/// it is continuous with a continuous derivative and never exceeds the amplitude. It depends
/// on the step index only (no state, no accumulated time).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gusts {
    /// Largest gust force per world axis [N].
    pub amplitude_n: [f64; 3],
    /// Time between independent knots [s]: the gusts' correlation time.
    pub period_s: f64,
    pub seed: u64,
}

/// SplitMix64's output function: a bijective mix of all 64 bits.
#[inline]
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Gusts {
    /// Steps between knots at step length `dt_s` (at least one).
    pub fn knot_steps(&self, dt_s: f64) -> u64 {
        (self.period_s / dt_s).round().max(1.0) as u64
    }

    /// The knot value of `axis` at knot `j`, in `[-1, 1)` (before the amplitude).
    #[inline]
    pub fn knot(&self, j: u64, axis: usize) -> f64 {
        let bits = splitmix64(self.seed ^ splitmix64(j.wrapping_mul(4).wrapping_add(axis as u64)));
        // 53 random bits: exactly representable, uniform on [0, 1).
        (bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// The gust force over step `k` when knots are `knot_steps` steps apart.
    #[inline]
    pub fn at_step(&self, k: u64, knot_steps: u64) -> Vector3<f64> {
        let (j, r) = (k / knot_steps, k % knot_steps);
        let u = r as f64 / knot_steps as f64;
        let s = u * u * (3.0 - 2.0 * u);
        Vector3::from_fn(|i, _| {
            let (a, b) = (self.knot(j, i), self.knot(j + 1, i));
            self.amplitude_n[i] * (a + (b - a) * s)
        })
    }

    /// The same gusts with a seed of their own for vehicle `index`: vehicles of one run feel
    /// independent gusts of the same strength.
    #[must_use]
    pub fn for_vehicle(&self, index: usize) -> Self {
        Self { seed: splitmix64(self.seed ^ splitmix64(!(index as u64))), ..*self }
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
    #[serde(default)]
    pub gusts: Option<Gusts>,
}

impl DisturbanceModel {
    pub fn is_none(&self) -> bool {
        self.pulses.is_empty() && self.attitude.is_none() && self.wind.is_none() && self.gusts.is_none()
    }

    /// The disturbance held over step `k`.
    pub fn sample(&self, k: u64, dt_s: f64) -> Disturbance {
        let t = k as f64 * dt_s;
        let mut force = self.wind.as_ref().map_or_else(Vector3::zeros, |w| w.at(t));
        if let Some(g) = &self.gusts {
            force += g.at_step(k, g.knot_steps(dt_s));
        }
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

    fn gusts() -> Gusts {
        Gusts { amplitude_n: [0.5, 0.2, 0.0], period_s: 0.5, seed: 42 }
    }

    #[test]
    fn gusts_are_bounded_smooth_and_pass_through_their_knots() {
        let g = gusts();
        let n = g.knot_steps(1e-3);
        assert_eq!(n, 500);
        let mut prev = g.at_step(0, n);
        let mut largest = 0.0f64;
        for k in 1..20_000u64 {
            let f = g.at_step(k, n);
            for i in 0..3 {
                assert!(f[i].abs() <= g.amplitude_n[i], "step {k} axis {i}: {}", f[i]);
                // Smoothstep between knots at most 1.5 * 2a / n per step.
                assert!((f[i] - prev[i]).abs() <= 1.5 * 2.0 * g.amplitude_n[i] / n as f64 + 1e-15);
            }
            if k % n == 0 {
                assert_eq!(f[0], g.amplitude_n[0] * g.knot(k / n, 0));
            }
            largest = largest.max(f[0].abs());
            prev = f;
        }
        assert_eq!(prev[2], 0.0, "zero amplitude, no gust");
        assert!(largest > 0.3, "40 knots of a uniform draw reach beyond 60 % of 0.5 N: {largest}");
    }

    #[test]
    fn gusts_depend_on_seed_knot_and_axis_only() {
        let g = gusts();
        let again = gusts();
        assert_eq!(g.at_step(12_345, 500), again.at_step(12_345, 500));
        let other = Gusts { seed: 43, ..g };
        assert_ne!(g.knot(3, 0), other.knot(3, 0));
        assert_ne!(g.knot(3, 0), g.knot(3, 1));
        assert_ne!(g.knot(3, 0), g.knot(4, 0));
        assert_ne!(g.for_vehicle(0).seed, g.for_vehicle(1).seed);
        // Uniform on [-1, 1): the mean of many knots is near 0, the mean square near 1/3.
        let draws: Vec<f64> = (0..30_000).map(|j| g.knot(j, 1)).collect();
        let mean = draws.iter().sum::<f64>() / draws.len() as f64;
        let sq = draws.iter().map(|x| x * x).sum::<f64>() / draws.len() as f64;
        assert!(mean.abs() < 0.02 && (sq - 1.0 / 3.0).abs() < 0.02, "{mean} {sq}");
    }

    #[test]
    fn a_model_without_gusts_samples_what_it_did_before() {
        let mut model = DisturbanceModel {
            wind: Some(Wind::Constant { force_n: [0.1, -0.2, 0.3] }),
            ..Default::default()
        };
        let before = model.sample(777, 1e-3);
        assert_eq!(before.force_n, Vector3::new(0.1, -0.2, 0.3));
        model.gusts = Some(gusts());
        let after = model.sample(777, 1e-3);
        assert_eq!(after.force_n, before.force_n + gusts().at_step(777, 500));
    }

    #[test]
    fn gust_varies_with_time() {
        let w = Wind::Gust { mean_n: [0.1, 0.0, 0.0], amplitude_n: [0.0, 0.2, 0.0], omega_rad_s: 1.0 };
        assert_eq!(w.at(0.0), Vector3::new(0.1, 0.0, 0.0));
        assert!((w.at(std::f64::consts::FRAC_PI_2)[1] - 0.2).abs() < 1e-15);
    }
}
