//! The block's streaming metrics: per vehicle, the signals of every lane, then the sums of
//! every world in lane loops (struct of arrays, what `sim::metrics::MetricsObserver::add`
//! does per world, the same operations in the same order per lane), handed to each world's
//! observer at the end. The pulses and the L2 terms, which differ in shape per world, still
//! go to each world's observer step by step.

// Lane loops index several arrays with the same lane index (see `lanes`).
#![allow(clippy::needless_range_loop)]

use super::lanes::{L, L3};
use super::{leader_sample, Block, LANES};
use crate::metrics::{ErrorSums, MetricsObserver, TrackSums, TRANSIENT_S};
use control::formation::follower_target_from;
use nalgebra::Vector3;
use plant::rotation::wrap_angle;
use plant::Disturbance;

/// One tracked error of every lane, as `sim::metrics::ErrorStats` keeps it.
#[derive(Debug, Clone, Copy)]
struct ErrorLanes {
    all: L,
    after: L,
    peak_after: L,
    initial: L,
    settled: [bool; LANES],
    overshoot: L,
}

impl Default for ErrorLanes {
    fn default() -> Self {
        let z = [0.0; LANES];
        Self { all: z, after: z, peak_after: z, initial: z, settled: [false; LANES], overshoot: z }
    }
}

impl ErrorLanes {
    #[inline(always)]
    fn add(&mut self, first: bool, after: bool, e: &L) {
        for i in 0..LANES {
            self.all[i] += e[i] * e[i];
        }
        if first {
            self.initial = *e;
        }
        if after {
            for i in 0..LANES {
                self.after[i] += e[i] * e[i];
                self.peak_after[i] = self.peak_after[i].max(e[i]);
            }
            return;
        }
        for i in 0..LANES {
            let was = self.settled[i];
            let now = was || e[i] <= 0.1 * self.initial[i];
            // The overshoot starts at the error of the step it settles on (an Option's first
            // value), then takes the largest.
            let o = if was { self.overshoot[i].max(e[i]) } else { e[i] };
            self.overshoot[i] = if now { o } else { self.overshoot[i] };
            self.settled[i] = now;
        }
    }

    fn lane(&self, i: usize) -> ErrorSums {
        ErrorSums {
            all_sq: self.all[i],
            after_sq: self.after[i],
            peak_after: self.peak_after[i],
            initial: self.initial[i],
            overshoot: self.settled[i].then_some(self.overshoot[i]),
        }
    }
}

/// One vehicle slot's sums of every lane.
#[derive(Debug, Clone, Copy, Default)]
struct TrackLanes {
    err: ErrorLanes,
    dist: ErrorLanes,
    yaw_all: L,
    yaw_after: L,
    thrust: L,
    torque: L,
}

/// The sums of every vehicle slot and lane of a block, and the steps they hold.
#[derive(Debug, Clone, Default)]
pub(super) struct BlockStats {
    tracks: Vec<TrackLanes>,
    /// Per lane, the thrust the effort is measured from (the world's nominal hover thrust).
    hover: L,
    finite: [bool; LANES],
    steps: u64,
    steps_after: u64,
}

impl BlockStats {
    /// For `vehicles` slots; `metrics` the observers of the block's worlds (lanes beyond them
    /// repeat the last).
    pub(super) fn new(vehicles: usize, metrics: &[MetricsObserver]) -> Self {
        let at = |i: usize| &metrics[i.min(metrics.len() - 1)];
        Self {
            tracks: vec![TrackLanes::default(); vehicles],
            hover: core::array::from_fn(|i| at(i).hover_n()),
            finite: [true; LANES],
            steps: 0,
            steps_after: 0,
        }
    }
}

impl Block {
    /// Feeds step `t_s` of every world to its metrics: the signals `sim::metrics` computes
    /// from a frame, from the lanes (the trig of the step and of the leader's heading reused).
    /// Per vehicle, the signals of every lane come first, then their sums, in lane loops the
    /// compiler vectorises.
    #[inline(always)]
    pub(super) fn observe(&mut self, t_s: f64) {
        let main = &self.fleets[0];
        let lead = &main.outcomes[0];
        let lane = |x: &L3, i: usize| Vector3::new(x[0][i], x[1][i], x[2][i]);
        let pulse_free = self.pulse_free.map(|f| self.flying(f)).map(|f| &self.fleets[f]);
        let (first, after) = (self.stats.steps == 0, t_s >= TRANSIENT_S);
        for v in 0..main.slots.len() {
            let (o, t, geometry) = (&main.outcomes[v], &main.targets[v], &main.geometry[v]);
            let pulse_free = pulse_free.map(|f| &f.outcomes[v].x.p);
            let (mut err, mut yaw, mut distance, mut torque, mut response) =
                ([0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES], [0.0; LANES]);
            let mut finite = [false; LANES];
            for i in 0..LANES {
                let p = lane(&o.x.p, i);
                let leader = leader_sample(lead, i);
                // Both references computed, one kept: a select, not a branch, in every lane.
                let formation = follower_target_from(&main.delta[v][i], main.lead_psi[i], &leader).p;
                let (want, psi) = match geometry[i] {
                    Some(_) => (formation, leader.psi_rad),
                    None => (lane(&t.p, i), t.psi[i]),
                };
                err[i] = (want - p).norm();
                yaw[i] = psi - o.x.zeta[2][i];
                distance[i] = ((leader.p - p).norm() - geometry[i].map_or(0.0, |g| g.d_m)).abs();
                finite[i] =
                    [&o.x.p, &o.x.v, &o.x.zeta, &o.x.eta].iter().all(|x| x.iter().all(|a| a[i].is_finite()));
                torque[i] = lane(&o.torque, i).norm();
                response[i] = pulse_free.map_or(0.0, |f| (p - lane(f, i)).norm());
            }
            for y in &mut yaw {
                *y = wrap_angle(*y);
            }
            let hover = self.stats.hover;
            let stats = &mut self.stats;
            let s = &mut stats.tracks[v];
            s.err.add(first, after, &err);
            // A leader's lanes sum a distance too, which no world reads.
            s.dist.add(first, after, &distance);
            for i in 0..LANES {
                s.yaw_all[i] += yaw[i] * yaw[i];
                let x = o.thrust[i] - hover[i];
                s.thrust[i] += x * x;
                s.torque[i] += torque[i] * torque[i];
                stats.finite[i] &= finite[i];
            }
            if after {
                for i in 0..LANES {
                    s.yaw_after[i] += yaw[i] * yaw[i];
                }
            }
            if pulse_free.is_some() {
                for (i, metrics) in self.metrics.iter_mut().enumerate() {
                    metrics.add_response(v, t_s, err[i], response[i]);
                }
            }
            if let Some(f) = self.twin {
                for (i, metrics) in self.metrics.iter_mut().enumerate() {
                    let dist = Disturbance { force_n: lane(&o.force, i), torque_nm: lane(&o.dist_torque, i) };
                    let l2 =
                        metrics.l2_terms(&main.performance(v, i), &self.fleets[f].performance(v, i), &dist);
                    metrics.add_l2(v, l2);
                }
            }
        }
        self.stats.steps += 1;
        self.stats.steps_after += u64::from(after);
    }

    /// Hands every world's sums to its observer (once, at the end).
    pub(super) fn absorb_stats(&mut self) {
        let (stats, geometry) = (&self.stats, &self.fleets[0].geometry);
        for (i, metrics) in self.metrics.iter_mut().enumerate() {
            for (v, s) in stats.tracks.iter().enumerate() {
                let sums = TrackSums {
                    err: s.err.lane(i),
                    dist: geometry[v][i].map(|_| s.dist.lane(i)),
                    yaw_all_sq: s.yaw_all[i],
                    yaw_after_sq: s.yaw_after[i],
                    thrust_sq: s.thrust[i],
                    torque_sq: s.torque[i],
                    finite: stats.finite[i],
                };
                metrics.absorb(v, stats.steps, stats.steps_after, &sums);
            }
        }
    }
}
