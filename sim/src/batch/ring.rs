//! The leader's recent samples of every lane, for followers behind a fault-free link with a
//! delay and an exchange period (`sim::fleet::LeaderLink` without faults). Such a link hands
//! the follower at step `k` the sample of the last publishing step `j` (a multiple of the
//! period) with `j + delay <= k`, and nothing before the first arrives: a pure function of
//! `k`, so the block keeps the last steps' samples, struct of arrays, and reads each lane's
//! held one from them instead of queueing samples lane by lane.

// Lane loops index several arrays with the same lane (and axis) index (see `lanes`).
#![allow(clippy::needless_range_loop)]

use super::lanes::{Outcomes, L, L3};
use super::LANES;

/// The most steps kept: links whose delay plus period needs more fly `LeaderLink`s.
const MOST_STEPS: u64 = 1024;

/// A leader sample of every lane (`control::LeaderSample`'s fields) and the sine and cosine
/// of its heading (the leader step's own).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct LeadLanes {
    pub p: L3,
    pub v: L3,
    pub a: L3,
    pub psi: L,
    pub psi_rate: L,
    pub psi_acc: L,
    pub sin_psi: L,
    pub cos_psi: L,
}

impl LeadLanes {
    /// The sample of every lane from the leader's outcomes, as
    /// `sim::fleet::StepOutcome::leader_sample` takes it.
    #[inline(always)]
    pub(super) fn of(o: &Outcomes) -> Self {
        Self {
            p: o.x.p,
            v: o.x.v,
            a: o.dv,
            psi: o.x.zeta[2],
            psi_rate: o.x.eta[2],
            psi_acc: o.deta[2],
            sin_psi: o.sin[2],
            cos_psi: o.cos[2],
        }
    }
}

#[derive(Debug, Clone)]
pub(super) struct LeaderRing {
    /// The sample of step `j` at `j & mask`.
    steps: Vec<LeadLanes>,
    mask: u64,
    delay: [u64; LANES],
    every: [u64; LANES],
}

impl LeaderRing {
    /// None when some lane's link needs more than [`MOST_STEPS`] kept.
    pub(super) fn new(delay: [u64; LANES], every: [u64; LANES]) -> Option<Self> {
        let every = every.map(|e| e.max(1));
        let span =
            (0..LANES).map(|i| delay[i].checked_add(every[i])).try_fold(1u64, |m, s| Some(m.max(s?)))?;
        if span > MOST_STEPS {
            return None;
        }
        let len = span.next_power_of_two();
        Some(Self { steps: vec![LeadLanes::default(); len as usize], mask: len - 1, delay, every })
    }

    /// Keeps the leader's sample of step `k` (the steps must come in order).
    #[inline(always)]
    pub(super) fn push(&mut self, k: u64, o: &Outcomes) {
        self.steps[(k & self.mask) as usize] = LeadLanes::of(o);
    }

    /// The sample each lane's follower holds at step `k` (after [`LeaderRing::push`] of `k`)
    /// into `out`, and which lanes hold one yet into `some`.
    #[inline(always)]
    pub(super) fn held(&self, k: u64, out: &mut LeadLanes, some: &mut [bool; LANES]) {
        for i in 0..LANES {
            some[i] = k >= self.delay[i];
            let m = k.saturating_sub(self.delay[i]);
            let j = if self.every[i] == 1 { m } else { m - m % self.every[i] };
            let s = &self.steps[(j & self.mask) as usize];
            for a in 0..3 {
                out.p[a][i] = s.p[a][i];
                out.v[a][i] = s.v[a][i];
                out.a[a][i] = s.a[a][i];
            }
            out.psi[i] = s.psi[i];
            out.psi_rate[i] = s.psi_rate[i];
            out.psi_acc[i] = s.psi_acc[i];
            out.sin_psi[i] = s.sin_psi[i];
            out.cos_psi[i] = s.cos_psi[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fleet::LeaderLink;
    use control::LeaderSample;
    use nalgebra::Vector3;

    /// Leader outcomes whose every field names its step and lane.
    fn outcomes(k: u64) -> Outcomes {
        let mut o = Outcomes::default();
        for i in 0..LANES {
            let x = k as f64 + i as f64 / 100.0;
            for a in 0..3 {
                o.x.p[a][i] = x;
                o.x.v[a][i] = x + 0.1;
                o.dv[a][i] = x + 0.2;
            }
            (o.x.zeta[2][i], o.x.eta[2][i], o.deta[2][i]) = (x + 0.3, x + 0.4, x + 0.5);
            (o.sin[2][i], o.cos[2][i]) = (x + 0.6, x + 0.7);
        }
        o
    }

    #[test]
    fn each_lane_holds_what_its_leader_link_hands_over() {
        let delay: [u64; LANES] = core::array::from_fn(|i| [0, 1, 7, 50, 3, 0, 12, 31][i % 8]);
        let every: [u64; LANES] = core::array::from_fn(|i| [1, 1, 3, 1, 10, 4, 1, 2][i % 8]);
        let mut ring = LeaderRing::new(delay, every).expect("short links");
        let mut links: Vec<LeaderLink> = (0..LANES).map(|i| LeaderLink::new(delay[i], every[i])).collect();
        for k in 0..400 {
            let o = outcomes(k);
            ring.push(k, &o);
            let (mut held, mut some) = (LeadLanes::default(), [false; LANES]);
            ring.held(k, &mut held, &mut some);
            for i in 0..LANES {
                let lane = |x: &L3| Vector3::new(x[0][i], x[1][i], x[2][i]);
                let sample = LeaderSample {
                    p: lane(&o.x.p),
                    v: lane(&o.x.v),
                    a: lane(&o.dv),
                    psi_rad: o.x.zeta[2][i],
                    psi_rate_rad_s: o.x.eta[2][i],
                    psi_acc_rad_s2: o.deta[2][i],
                };
                links[i].publish(k, sample);
                let want = links[i].at(k).copied();
                assert_eq!(some[i], want.is_some(), "lane {i} step {k}");
                if let Some(w) = want {
                    let got = LeaderSample {
                        p: lane(&held.p),
                        v: lane(&held.v),
                        a: lane(&held.a),
                        psi_rad: held.psi[i],
                        psi_rate_rad_s: held.psi_rate[i],
                        psi_acc_rad_s2: held.psi_acc[i],
                    };
                    assert_eq!(got, w, "lane {i} step {k}");
                    let x = w.p[0];
                    assert_eq!(
                        (held.sin_psi[i], held.cos_psi[i]),
                        (x + 0.6, x + 0.7),
                        "the same step's trig"
                    );
                }
            }
        }
    }

    #[test]
    fn links_longer_than_kept_are_left_to_leader_links() {
        assert!(LeaderRing::new([MOST_STEPS; LANES], [1; LANES]).is_none());
        assert!(LeaderRing::new([u64::MAX; LANES], [1; LANES]).is_none());
        assert!(LeaderRing::new([MOST_STEPS - 1; LANES], [1; LANES]).is_some());
    }
}
