//! The disturbance force of one lane with what does not change from step to step kept.

use nalgebra::Vector3;
use plant::DisturbanceModel;

/// What `plant::DisturbanceModel::force_at` recomputes at every step, kept: the pulses' step
/// ranges and the gusts' knot spacing (fixed for a `dt`), the two gust knots around the step
/// (fixed for a knot period; a pure function of seed, knot and axis). The same values, so the
/// same force, bit for bit.
#[derive(Debug, Clone, Default)]
pub(crate) struct Forcing {
    pub(super) dt_bits: Option<u64>,
    /// `(on, off, axis, force_n)` of every pulse, in the model's order.
    pulses: Vec<(u64, u64, usize, f64)>,
    knot_steps: u64,
    /// The knot index `j` and the knots `j`, `j + 1` of every axis.
    knots: Option<(u64, [f64; 3], [f64; 3])>,
}

impl Forcing {
    pub(super) fn new(model: &DisturbanceModel, dt_s: f64) -> Self {
        let pulses = model
            .pulses
            .iter()
            .map(|p| {
                let (on, off) = p.steps(dt_s);
                (on, off, p.axis.index(), p.force_n)
            })
            .collect();
        let knot_steps = model.gusts.as_ref().map_or(1, |g| g.knot_steps(dt_s));
        Self { dt_bits: Some(dt_s.to_bits()), pulses, knot_steps, knots: None }
    }

    /// `model.force_at(k, dt_s)`, operation for operation (`plant::Gusts::at_step` with the
    /// knots kept).
    pub(super) fn force_at(&mut self, model: &DisturbanceModel, k: u64, dt_s: f64) -> Vector3<f64> {
        let t = k as f64 * dt_s;
        let mut force = model.wind.as_ref().map_or_else(Vector3::zeros, |w| w.at(t));
        if let Some(g) = &model.gusts {
            let knot_steps = self.knot_steps;
            let (j, r) = (k / knot_steps, k % knot_steps);
            let (_, a, b) = match self.knots {
                Some(held) if held.0 == j => held,
                _ => *self.knots.insert(knots(g, j)),
            };
            let u = r as f64 / knot_steps as f64;
            let s = u * u * (3.0 - 2.0 * u);
            force += Vector3::from_fn(|i, _| g.amplitude_n[i] * (a[i] + (b[i] - a[i]) * s));
        }
        for &(on, off, axis, force_n) in &self.pulses {
            if (on..off).contains(&k) {
                force[axis] += force_n;
            }
        }
        force
    }
}

/// Gust knots `j` and `j + 1` of every axis.
fn knots(g: &plant::Gusts, j: u64) -> (u64, [f64; 3], [f64; 3]) {
    (j, core::array::from_fn(|i| g.knot(j, i)), core::array::from_fn(|i| g.knot(j + 1, i)))
}
