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

    /// Adds one step's signals of vehicle slot `v` in every lane (`after`: past the transient).
    #[inline(always)]
    fn add(&mut self, v: usize, after: bool, x: &LaneSignals<'_>, finite: &[bool; LANES]) {
        let first = self.steps == 0;
        let s = &mut self.tracks[v];
        s.err.add(first, after, x.err);
        if let Some(distance) = x.distance {
            s.dist.add(first, after, distance);
        }
        for i in 0..LANES {
            s.yaw_all[i] += x.yaw[i] * x.yaw[i];
            let f = x.thrust[i] - self.hover[i];
            s.thrust[i] += f * f;
            s.torque[i] += x.torque[i] * x.torque[i];
            self.finite[i] &= finite[i];
        }
        if after {
            for i in 0..LANES {
                s.yaw_after[i] += x.yaw[i] * x.yaw[i];
            }
        }
    }

    /// Counts a step whose vehicle slots have all been added.
    fn step_done(&mut self, after: bool) {
        self.steps += 1;
        self.steps_after += u64::from(after);
    }

    /// Hands lane `i`'s sums to its world's observer; `followers[v]`: slot `v` is a follower.
    fn absorb_into(&self, i: usize, followers: &[bool], metrics: &mut MetricsObserver) {
        for (v, s) in self.tracks.iter().enumerate() {
            let sums = TrackSums {
                err: s.err.lane(i),
                dist: followers[v].then(|| s.dist.lane(i)),
                yaw_all_sq: s.yaw_all[i],
                yaw_after_sq: s.yaw_after[i],
                thrust_sq: s.thrust[i],
                torque_sq: s.torque[i],
                finite: self.finite[i],
            };
            metrics.absorb(v, self.steps, self.steps_after, &sums);
        }
    }
}

/// One step's signals of one vehicle slot in every lane, as `sim::metrics::Signals` has them
/// per world (the yaw error wrapped, the torque a norm).
struct LaneSignals<'a> {
    err: &'a L,
    /// None for a slot with no follower lane (the leader's): no world reads its distance.
    distance: Option<&'a L>,
    yaw: &'a L,
    thrust: &'a L,
    torque: &'a L,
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
        let after = t_s >= TRANSIENT_S;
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
            let follower = geometry.iter().any(Option::is_some);
            let signals = LaneSignals {
                err: &err,
                distance: follower.then_some(&distance),
                yaw: &yaw,
                thrust: &o.thrust,
                torque: &torque,
            };
            self.stats.add(v, after, &signals, &finite);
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
        self.stats.step_done(after);
    }

    /// Hands every world's sums to its observer (once, at the end).
    pub(super) fn absorb_stats(&mut self) {
        let geometry = &self.fleets[0].geometry;
        for (i, metrics) in self.metrics.iter_mut().enumerate() {
            let followers: Vec<bool> = geometry.iter().map(|g| g[i].is_some()).collect();
            self.stats.absorb_into(i, &followers, metrics);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fleet::Role;
    use crate::metrics::Signals;
    use control::{Geometry, HinfDesign};

    fn observer() -> MetricsObserver {
        let g = Geometry { d_m: 1.5, rho_rad: 0.3, sigma_rad: 0.2 };
        MetricsObserver::new(
            &[Role::Leader, Role::Follower(g)],
            &HinfDesign::default(),
            &Default::default(),
            &[],
            30.0,
        )
    }

    /// A signal of every lane at step `k`: settling errors that overshoot, with NaN and
    /// infinities in some lanes, wrapped yaw errors, thrust and torque around hover.
    fn signal(k: u64, v: usize, i: usize, salt: f64) -> f64 {
        let t = k as f64 * 0.01;
        let decay = (-(t * (0.3 + 0.1 * i as f64))).exp();
        let x = decay * (1.0 + salt) + 0.05 * (t * (1.0 + i as f64 + v as f64)).sin().abs();
        match (i, k) {
            (3, 500..=510) => f64::NAN,
            (5, 2000) => f64::INFINITY,
            _ => x,
        }
    }

    #[test]
    fn lane_sums_give_each_world_the_metrics_its_own_observer_gives() {
        // The same signals through MetricsObserver::add (world by world, as the scalar runner
        // feeds them) and through the lanes' sums: every world's metrics to the bit.
        let mut scalar: Vec<MetricsObserver> = (0..LANES).map(|_| observer()).collect();
        let mut stats = BlockStats::new(2, &scalar);
        let dt_s = 0.01;
        for k in 0..3_000u64 {
            let t_s = k as f64 * dt_s;
            let after = t_s >= TRANSIENT_S;
            for v in 0..2 {
                let lanes = |salt: f64| -> L { core::array::from_fn(|i| signal(k, v, i, salt)) };
                let (err, distance) = (lanes(0.0), lanes(0.5));
                let yaw: L = core::array::from_fn(|i| wrap_angle(4.0 * signal(k, v, i, 1.0) - 1.0));
                let thrust: L = core::array::from_fn(|i| 12.0 + signal(k, v, i, 2.0));
                let torque = lanes(3.0);
                let finite: [bool; LANES] = core::array::from_fn(|i| err[i].is_finite());
                let x = LaneSignals {
                    err: &err,
                    distance: (v == 1).then_some(&distance),
                    yaw: &yaw,
                    thrust: &thrust,
                    torque: &torque,
                };
                stats.add(v, after, &x, &finite);
                for (i, m) in scalar.iter_mut().enumerate() {
                    let s = Signals {
                        finite: finite[i],
                        err_m: err[i],
                        distance_m: (v == 1).then_some(distance[i]),
                        yaw_err_rad: yaw[i],
                        thrust_n: thrust[i],
                        torque_nm: torque[i],
                        response_m: None,
                        l2: None,
                    };
                    m.add(v, t_s, &s);
                }
            }
            stats.step_done(after);
            scalar.iter_mut().for_each(MetricsObserver::step_done);
        }
        for (i, want) in scalar.into_iter().enumerate() {
            let mut got = observer();
            stats.absorb_into(i, &[false, true], &mut got);
            let (got, want) = (got.finish(), want.finish());
            let json = |m: &crate::metrics::RunMetrics| serde_json::to_string(m).expect("metrics serialise");
            assert_eq!(json(&got), json(&want), "lane {i}");
            assert!(want.vehicles[0].overshoot_m.is_some(), "lane {i} settles and overshoots");
        }
    }
}
