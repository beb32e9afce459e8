//! REPORT.md's verdict on hinf-i (issue 16's targets) and the certificate lines: the
//! measured incremental L2 gain of every controller's leader and follower loops against gamma.
//!
//! Targets, each judged per case against the same case flown by H-infinity (and IBS):
//! - model error (plus30, minus30, mass20): formation and leader RMSE after the transient
//!   below [`STEADY_LIMIT_M`];
//! - pulses: worst recovery within [`RECOVERY_SLACK`] of H-infinity's;
//! - overshoot no worse than H-infinity's (to [`TIE_M`]);
//! - nominal: error no larger than H-infinity's (to [`TIE_M`]);
//! - the follower's measured L2 gain below gamma.

use crate::metrics::RunMetrics;
use crate::mission::ControllerKind;
use crate::scenario::Circumstance;
use crate::study::{fmt_m, recovery_text, worst_recovery, CaseResult, STUDIED};
use std::fmt::Write as _;

pub const STEADY_LIMIT_M: f64 = 0.005;
pub const RECOVERY_SLACK: f64 = 1.10;
/// Differences below a millimetre are ties.
pub const TIE_M: f64 = 1e-3;

fn find<'a>(results: &'a [CaseResult], like: &CaseResult, kind: ControllerKind) -> Option<&'a RunMetrics> {
    results
        .iter()
        .find(|x| {
            x.case.controller == kind
                && x.case.scenario == like.case.scenario
                && x.case.circumstance == like.case.circumstance
        })
        .map(|x| &x.metrics)
}

/// The larger of the leader's and the worst follower's error; no sample counts as none.
fn error(m: &RunMetrics) -> f64 {
    [m.formation_rmse_after_m, m.leader_rmse_after_m].into_iter().flatten().fold(0.0, f64::max)
}

/// The largest overshoot of `m` and of `h` over the vehicles where both have one: a vehicle
/// that never came within 10 % of its initial error (H-infinity's offset) has none to compare.
fn overshoots(m: &RunMetrics, h: &RunMetrics) -> (f64, f64) {
    m.vehicles.iter().zip(&h.vehicles).fold((0.0, 0.0), |(a, b), (x, y)| {
        match (x.overshoot_m, y.overshoot_m) {
            (Some(x), Some(y)) => (f64::max(a, x), f64::max(b, y)),
            _ => (a, b),
        }
    })
}

/// One target: how many cases meet it, and the others with their numbers.
#[derive(Default)]
struct Tally {
    met: usize,
    total: usize,
    misses: Vec<String>,
}

impl Tally {
    fn add(&mut self, ok: bool, miss: impl FnOnce() -> String) {
        self.total += 1;
        if ok {
            self.met += 1;
        } else {
            self.misses.push(miss());
        }
    }

    fn line(&self, what: &str) -> String {
        let misses = if self.misses.is_empty() {
            String::new()
        } else {
            format!(" Not in: {}.", self.misses.join("; "))
        };
        format!("- **{what}**: met in {} of {} cases.{misses}\n", self.met, self.total)
    }
}

/// The hinf-i section: every target, case by case against H-infinity and IBS.
pub fn hinf_i_section(results: &[CaseResult], gamma: f64) -> String {
    let (mut steady, mut recovery, mut over, mut nominal, mut best, mut l2) = (
        Tally::default(),
        Tally::default(),
        Tally::default(),
        Tally::default(),
        Tally::default(),
        Tally::default(),
    );
    for r in results.iter().filter(|x| x.case.controller == ControllerKind::HinfI) {
        let (Some(h), Some(b)) =
            (find(results, r, ControllerKind::Hinf), find(results, r, ControllerKind::Ibs))
        else {
            continue;
        };
        let m = &r.metrics;
        let name = format!("{} {}", r.case.scenario, r.case.circumstance);
        use Circumstance::*;
        if matches!(r.case.circumstance, Plus30 | Minus30 | Mass20) {
            let nominal = results
                .iter()
                .find(|x| {
                    x.case.controller == ControllerKind::HinfI
                        && x.case.scenario == r.case.scenario
                        && x.case.circumstance == Nominal
                })
                .map(|x| error(&x.metrics));
            // Both errors, so a miss says whether the leader's own tracking of its reference
            // or the follower's lag behind the leader sets it.
            let opt = |x: Option<f64>| x.map_or_else(|| "none".to_string(), fmt_m);
            let parts =
                format!("leader {}, follower {}", opt(m.leader_rmse_after_m), opt(m.formation_rmse_after_m));
            steady.add(error(m) < STEADY_LIMIT_M, || match nominal {
                Some(n) => format!("{name} ({parts}; nominal {})", fmt_m(n)),
                None => format!("{name} ({parts})"),
            });
        }
        if let (Some(Some(rh)), Some(ri)) = (worst_recovery(h), worst_recovery(m)) {
            let ok = ri.is_some_and(|ri| ri <= RECOVERY_SLACK * rh);
            recovery.add(ok, || {
                format!(
                    "{name} (hinf-i {}, H-inf {})",
                    recovery_text(Some(ri)),
                    recovery_text(Some(Some(rh)))
                )
            });
        }
        let (oi, oh) = overshoots(m, h);
        over.add(oi <= oh + TIE_M, || format!("{name} (hinf-i {}, H-inf {})", fmt_m(oi), fmt_m(oh)));
        if r.case.circumstance == Nominal {
            nominal.add(error(m) <= error(h) + TIE_M, || {
                format!("{name} (hinf-i {}, H-inf {})", fmt_m(error(m)), fmt_m(error(h)))
            });
        }
        let better = error(h).min(error(b));
        best.add(error(m) <= better + TIE_M, || {
            format!("{name} (hinf-i {}, best of H-inf and IBS {})", fmt_m(error(m)), fmt_m(better))
        });
        if let Some(g) = m.vehicles.iter().skip(1).filter_map(|v| v.l2_gain).reduce(f64::max) {
            l2.add(g < gamma, || format!("{name} ({g:.3})"));
        }
    }
    let mut s = String::from("\n## hinf-i against its targets\n\n");
    s.push_str(
        "hinf-i is H-infinity with integral action through a disturbance observer \
        (`docs/MODEL-hinf-i.md`): the tracking gains are Theorem 2's for gamma_T = sqrt(gamma^2 \
        - 1), the observer low-passes the specific force the vehicle's own applied thrust does \
        not explain, and a thrust-to-mass estimate projected to 0.5-2 x the nominal mass flies \
        the cascade for the mass it learns. Ties are within 1 mm.\n\n",
    );
    s.push_str(&steady.line(&format!("Steady error under model error below {} mm", STEADY_LIMIT_M * 1e3)));
    s.push_str(&recovery.line("Pulse recovery within 10 % of H-infinity's"));
    s.push_str(&over.line("Overshoot no worse than H-infinity's"));
    s.push_str(&nominal.line("Nominal paths as good as H-infinity's"));
    s.push_str(&best.line("Error no larger than the better of H-infinity and IBS"));
    s.push_str(&l2.line(&format!("Follower's measured L2 gain below gamma = {gamma}")));
    s
}

/// One line per controller: the largest measured incremental L2 gain of the leader and of
/// the followers over the disturbed cases, against gamma.
pub fn certificate(results: &[CaseResult], gamma: f64) -> String {
    let mut s = String::from("\n## Certificate: measured incremental L2 gain against gamma\n\n");
    let _ = writeln!(
        s,
        "Largest `sqrt(sum |z - z_twin|^2 / sum |d|^2)` over the disturbed cases (MODEL.md \
        section 8). Theorem 2 bounds the H-infinity loop by gamma = {gamma} and hinf-i by \
        sqrt(gamma_T^2 + 1) = gamma (both only up to the cascade, which is outside the \
        theorems); IBS has no such bound. A follower's numerator also holds its response to the \
        leader's disturbance, which its own `d` in the denominator does not count.\n"
    );
    for kind in STUDIED {
        let worst = |leader: bool| {
            results
                .iter()
                .filter(|x| x.case.controller == kind)
                .flat_map(|x| {
                    let name = format!("{} {}", x.case.scenario, x.case.circumstance);
                    x.metrics
                        .vehicles
                        .iter()
                        .enumerate()
                        .filter(move |(i, _)| (*i == 0) == leader)
                        .filter_map(move |(_, v)| v.l2_gain.map(|g| (g, name.clone())))
                })
                .max_by(|a, b| a.0.total_cmp(&b.0))
        };
        let text = |w: Option<(f64, String)>| match w {
            None => "not measured".to_string(),
            Some((g, name)) => {
                let verdict = if g <= gamma { "within" } else { "above" };
                format!("{g:.3} ({name}), {verdict} gamma")
            }
        };
        // In `disturbed` both vehicles get the same signals, so against the pair's disturbance
        // the follower's ratio is its own over sqrt 2.
        let pair = results
            .iter()
            .filter(|x| x.case.controller == kind && x.case.circumstance == Circumstance::Disturbed)
            .filter_map(|x| x.metrics.vehicles.get(1).and_then(|v| v.l2_gain))
            .fold(None, |acc: Option<f64>, g| Some(acc.map_or(g, |a| a.max(g))))
            .map_or_else(String::new, |g| {
                format!(" Against both vehicles' disturbance (`disturbed`): follower {:.3}.", g / 2f64.sqrt())
            });
        let _ =
            writeln!(s, "- **{kind}**: leader {}; follower {}.{pair}", text(worst(true)), text(worst(false)));
    }
    s
}
