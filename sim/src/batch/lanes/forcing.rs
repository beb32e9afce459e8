//! The disturbance force of every lane of a slot (`plant::DisturbanceModel::force_at`), as
//! lane loops: the wind, the gusts between their two knots, the pulses, each lane's terms in
//! the model's order, so the same bits. What does not change from step to step is kept: the
//! pulses' step ranges, the gusts' knot spacing (fixed for a `dt`) and the two knots around
//! the step (a pure function of seed, knot and axis), with each lane's position between its
//! knots counted rather than divided out at every step.

// Lane loops index several arrays with the same lane (and axis) index (see `lanes`).
#![allow(clippy::needless_range_loop)]

use super::{L, L3, LANES, Z, Z3};
use plant::{DisturbanceModel, Gusts, Wind};

/// One pulse of every lane (the `n`-th of each lane's model; lanes with fewer have none).
#[derive(Debug, Clone, Copy)]
struct PulseLanes {
    on: [u64; LANES],
    off: [u64; LANES],
    axis: [usize; LANES],
    force_n: L,
}

#[derive(Debug, Clone)]
pub(crate) struct ForceLanes {
    dt_bits: Option<u64>,
    /// The step the knot counters stand at; another `k` recounts them by division.
    next_k: u64,
    /// A constant wind (zero when none).
    wind: L3,
    /// Lanes whose wind is a sinusoid: computed by `plant::Wind::at`, lane by lane.
    waves: Vec<(usize, Wind)>,
    gusts: [Option<Gusts>; LANES],
    amplitude: L3,
    knot_steps: [u64; LANES],
    /// Each lane's knot `j` and step `r` within it, at `next_k`.
    knot: [u64; LANES],
    within: [u64; LANES],
    /// The knots `j` and `j + 1` of every axis.
    from: L3,
    to: L3,
    pulses: Vec<PulseLanes>,
}

impl Default for ForceLanes {
    fn default() -> Self {
        Self {
            dt_bits: None,
            next_k: 0,
            wind: Z3,
            waves: Vec::new(),
            gusts: [None; LANES],
            amplitude: Z3,
            knot_steps: [1; LANES],
            knot: [0; LANES],
            within: [0; LANES],
            from: Z3,
            to: Z3,
            pulses: Vec::new(),
        }
    }
}

impl ForceLanes {
    fn new(models: &[DisturbanceModel], dt_s: f64) -> Self {
        let mut f = Self { dt_bits: Some(dt_s.to_bits()), next_k: u64::MAX, ..Self::default() };
        for (i, m) in models.iter().enumerate().take(LANES) {
            match &m.wind {
                Some(Wind::Constant { force_n }) => (0..3).for_each(|a| f.wind[a][i] = force_n[a]),
                Some(w) => f.waves.push((i, w.clone())),
                None => {}
            }
            if let Some(g) = &m.gusts {
                f.gusts[i] = Some(*g);
                f.knot_steps[i] = g.knot_steps(dt_s);
                (0..3).for_each(|a| f.amplitude[a][i] = g.amplitude_n[a]);
            }
            for (n, p) in m.pulses.iter().enumerate() {
                if f.pulses.len() <= n {
                    let none =
                        PulseLanes { on: [u64::MAX; LANES], off: [0; LANES], axis: [0; LANES], force_n: Z };
                    f.pulses.push(none);
                }
                let (on, off) = p.steps(dt_s);
                let lanes = &mut f.pulses[n];
                (lanes.on[i], lanes.off[i], lanes.axis[i], lanes.force_n[i]) =
                    (on, off, p.axis.index(), p.force_n);
            }
        }
        f
    }

    /// `models[i].force_at(k, dt_s)` of every lane `i`, into `force`.
    #[inline(always)]
    pub(crate) fn force_at(&mut self, models: &[DisturbanceModel], k: u64, dt_s: f64, force: &mut L3) {
        if self.dt_bits != Some(dt_s.to_bits()) {
            *self = Self::new(models, dt_s);
        }
        *force = self.wind;
        for (i, w) in &self.waves {
            let v = w.at(k as f64 * dt_s);
            (0..3).for_each(|a| force[a][*i] = v[a]);
        }
        self.advance(k);
        let mut s: L = Z;
        for i in 0..LANES {
            let u = self.within[i] as f64 / self.knot_steps[i] as f64;
            s[i] = u * u * (3.0 - 2.0 * u);
        }
        for a in 0..3 {
            for i in 0..LANES {
                let (from, to) = (self.from[a][i], self.to[a][i]);
                let with = force[a][i] + self.amplitude[a][i] * (from + (to - from) * s[i]);
                force[a][i] = if self.gusts[i].is_some() { with } else { force[a][i] };
            }
        }
        // A pulse before its onset or after its end adds nothing, not even `+ 0.0`.
        for p in &self.pulses {
            for i in 0..LANES {
                let on = (p.on[i]..p.off[i]).contains(&k);
                for a in 0..3 {
                    let with = force[a][i] + p.force_n[i];
                    force[a][i] = if on && p.axis[i] == a { with } else { force[a][i] };
                }
            }
        }
    }

    /// Moves every lane's knot counters to step `k`, and its knots when it enters a new one.
    #[inline(always)]
    fn advance(&mut self, k: u64) {
        let next = k == self.next_k;
        self.next_k = k.wrapping_add(1);
        for i in 0..LANES {
            let Some(g) = &self.gusts[i] else { continue };
            let n = self.knot_steps[i];
            let (j, r) = match (next, self.within[i] + 1) {
                (true, r) if r < n => (self.knot[i], r),
                (true, _) => (self.knot[i] + 1, 0),
                (false, _) => (k / n, k % n),
            };
            if !next || j != self.knot[i] {
                for a in 0..3 {
                    (self.from[a][i], self.to[a][i]) = (g.knot(j, a), g.knot(j + 1, a));
                }
            }
            (self.knot[i], self.within[i]) = (j, r);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use plant::{Axis, ForcePulse};

    fn model(i: usize) -> DisturbanceModel {
        let pulse = |axis, start_s: f64, force_n| ForcePulse { axis, start_s, duration_s: 0.25, force_n };
        DisturbanceModel {
            pulses: match i % 3 {
                0 => vec![],
                1 => vec![pulse(Axis::X, 0.5, -2.0), pulse(Axis::Z, 0.6, 1.5), pulse(Axis::X, 0.7, 0.5)],
                _ => vec![pulse(Axis::Y, 0.2 + 0.1 * i as f64, 3.0)],
            },
            attitude: None,
            wind: match i % 4 {
                0 => None,
                1 => Some(Wind::Constant { force_n: [0.1 * i as f64, -0.2, -0.0] }),
                2 => Some(Wind::Gust {
                    mean_n: [0.1, 0.0, 0.2],
                    amplitude_n: [0.3, 0.1, 0.0],
                    omega_rad_s: 2.0,
                }),
                _ => Some(Wind::Constant { force_n: [-0.0, 0.0, 0.3] }),
            },
            gusts: (!i.is_multiple_of(5)).then_some(Gusts {
                amplitude_n: [0.3, 0.2, 0.1],
                period_s: 0.05 + 0.1 * i as f64,
                seed: i as u64,
            }),
        }
    }

    #[test]
    fn every_lane_feels_its_models_force_bit_for_bit_through_steps_and_jumps() {
        let models: Vec<DisturbanceModel> = (0..LANES).map(model).collect();
        let dt_s = 1e-3;
        let mut lanes = ForceLanes::default();
        let mut force = Z3;
        // Steps one by one across knots and pulses, a jump forward (a fork), and back.
        let ks = (0..1500).chain(4000..4100).chain(0..10).chain(7777..7800);
        for k in ks {
            lanes.force_at(&models, k, dt_s, &mut force);
            for (i, m) in models.iter().enumerate() {
                let want = m.force_at(k, dt_s);
                for a in 0..3 {
                    assert_eq!(force[a][i].to_bits(), want[a].to_bits(), "lane {i} axis {a} step {k}");
                }
            }
        }
    }
}
