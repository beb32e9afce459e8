//! The offline delay and loss sweeps of issue 12 (`RELIABILITY.md`): the
//! after-transient formation RMSE of one run per (controller, delay, loss, seed), the delay
//! margin, percentiles over seeds, and the SVG plots.
//!
//! A run is the offline runner with [`crate::fleet::LinkFaults`] on every leader link; the
//! leader publishes every [`Setup::exchange_every_steps`] control steps (100 Hz at 1 ms). The
//! formation error is the metrics' (MODEL.md section 8): the follower's distance from the spot
//! the leader's *true* state at the same step puts it, so delay and loss show up as error.

use crate::figures::{chart, Series};
use crate::fleet::{LinkFaults, Loss};
use crate::mission::{ControllerKind, RunSpec};
use crate::runner::evaluate;
use crate::scenario::{Circumstance, Scenario, ScenarioError};

/// The delay margin's criterion: the first delay whose after-transient formation RMSE is above
/// this (m), or whose run diverges.
pub const MARGIN_RMSE_M: f64 = 0.20;
/// An after-transient RMSE above this (m), or a non-finite state, counts as diverged.
pub const DIVERGED_M: f64 = 10.0;
/// The brief's delay levels (ms).
pub const DELAYS_MS: [u64; 6] = [0, 10, 20, 50, 100, 200];
/// The brief's loss levels (fraction of samples).
pub const LOSSES: [f64; 4] = [0.01, 0.05, 0.10, 0.30];
/// Mean burst length of the bursty (Gilbert) loss, in samples: 50 ms at 100 Hz.
pub const MEAN_BURST_SAMPLES: f64 = 5.0;

#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error("gain design: {0}")]
    Gains(#[from] control::GainError),
}

/// What every run of a sweep shares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setup {
    pub scenario: &'static str,
    pub circumstance: Circumstance,
    pub followers: usize,
    /// `None`: the scenario's own duration.
    pub duration_s: Option<f64>,
    pub exchange_every_steps: u64,
}

impl Default for Setup {
    /// path1, nominal, one follower, the whole 160 s, 100 Hz exchange.
    fn default() -> Self {
        Self {
            scenario: "path1",
            circumstance: Circumstance::Nominal,
            followers: 1,
            duration_s: None,
            exchange_every_steps: 10,
        }
    }
}

/// One run's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome {
    /// After-transient formation RMSE (m), worst follower.
    Rmse(f64),
    Diverged,
}

impl Outcome {
    /// The RMSE, infinite when diverged (so it sorts last and fails every bound).
    pub fn rmse_m(self) -> f64 {
        match self {
            Outcome::Rmse(x) => x,
            Outcome::Diverged => f64::INFINITY,
        }
    }

    pub fn within(self, bound_m: f64) -> bool {
        self.rmse_m() <= bound_m
    }
}

impl Setup {
    /// The run of `controller` with a leader-link delay of `delay_ms` and `faults`.
    pub fn spec(
        &self,
        controller: ControllerKind,
        delay_ms: u64,
        faults: LinkFaults,
    ) -> Result<RunSpec, SweepError> {
        let mut spec =
            RunSpec::new(Scenario::named(self.scenario)?, self.circumstance, controller, self.followers)?;
        if let Some(d) = self.duration_s {
            spec.duration_s = d;
        }
        spec.delay_steps = (delay_ms as f64 * 1e-3 / spec.dt_s).round() as u64;
        spec.exchange_every_steps = self.exchange_every_steps;
        spec.link_faults = faults;
        Ok(spec)
    }

    pub fn run(
        &self,
        controller: ControllerKind,
        delay_ms: u64,
        faults: LinkFaults,
    ) -> Result<Outcome, SweepError> {
        Ok(outcome(&self.spec(controller, delay_ms, faults)?))
    }
}

/// Runs `spec` and judges it.
pub fn outcome(spec: &RunSpec) -> Outcome {
    let m = evaluate(spec, &mut []);
    match m.formation_rmse_after_m {
        Some(x) if m.finite && x <= DIVERGED_M => Outcome::Rmse(x),
        _ => Outcome::Diverged,
    }
}

/// The delay margin of one controller, without jitter or loss (deterministic).
#[derive(Debug, Clone, PartialEq)]
pub struct Margin {
    /// The largest delay (ms) tried that stayed within [`MARGIN_RMSE_M`].
    pub last_within_ms: Option<u64>,
    /// The first delay (ms) that did not; `None` when none up to the search's end did.
    pub margin_ms: Option<u64>,
    /// Every delay tried, ascending, with its outcome.
    pub tried: Vec<(u64, Outcome)>,
}

/// Tries `levels_ms` (ascending), then doubles the last level up to `max_ms` until a delay
/// exceeds [`MARGIN_RMSE_M`], then bisects to 1 ms between the last delay within it and the
/// first beyond (the error grows with the delay, as the lag of the leader's reference does).
pub fn delay_margin(
    setup: &Setup,
    controller: ControllerKind,
    levels_ms: &[u64],
    max_ms: u64,
) -> Result<Margin, SweepError> {
    let mut tried = Vec::new();
    let try_at = |ms: u64, tried: &mut Vec<(u64, Outcome)>| -> Result<bool, SweepError> {
        let o = setup.run(controller, ms, LinkFaults::default())?;
        tried.push((ms, o));
        Ok(o.within(MARGIN_RMSE_M))
    };
    let mut last_within = None;
    let mut first_beyond = None;
    let mut levels: Vec<u64> = levels_ms.to_vec();
    let mut i = 0;
    while i < levels.len() {
        let ms = levels[i];
        if try_at(ms, &mut tried)? {
            last_within = Some(ms);
            if i + 1 == levels.len() && ms < max_ms {
                levels.push((ms.max(1) * 2).min(max_ms));
            }
        } else {
            first_beyond = Some(ms);
            break;
        }
        i += 1;
    }
    if let (Some(mut lo), Some(mut hi)) = (last_within, first_beyond) {
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if try_at(mid, &mut tried)? {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        last_within = Some(lo);
        first_beyond = Some(hi);
    }
    tried.sort_by_key(|(ms, _)| *ms);
    Ok(Margin { last_within_ms: last_within, margin_ms: first_beyond, tried })
}

/// p50 and p99 (nearest rank) of the RMSE over seeds; a diverged run is infinite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Percentiles {
    pub p50_m: f64,
    pub p99_m: f64,
    pub n: usize,
}

/// Nearest-rank percentiles of `values`: p99 of ten runs is the largest.
pub fn percentiles(values: &[f64]) -> Percentiles {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let rank = |q: f64| {
        if v.is_empty() {
            return f64::NAN;
        }
        let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
        v[i]
    };
    Percentiles { p50_m: rank(0.5), p99_m: rank(0.99), n: v.len() }
}

/// The faults of a delay-sweep point: `jitter_frac` around the delay, no loss.
pub fn jitter(jitter_frac: f64, seed: u64) -> LinkFaults {
    LinkFaults { jitter_frac, loss: Loss::None, seed }
}

/// The faults of a loss-sweep point: random or bursty ([`MEAN_BURST_SAMPLES`]) at `rate`.
pub fn loss(rate: f64, bursty: bool, seed: u64) -> LinkFaults {
    let loss = if bursty { Loss::bursty(rate, MEAN_BURST_SAMPLES) } else { Loss::Random { p: rate } };
    LinkFaults { jitter_frac: 0.0, loss, seed }
}

/// One plotted line: a controller (or a variant) and its points `(x, Percentiles)`.
#[derive(Debug, Clone)]
pub struct Line {
    pub name: String,
    pub points: Vec<(f64, Percentiles)>,
}

/// Formation error (cm) against `x_label`: p50 solid, p99 dashed, one colour per line, and the
/// `bound_m` a target sets, dotted grey. Diverged points (infinite) are left out of the line.
pub fn plot(title: &str, x_label: &str, lines: &[Line], bound_m: f64) -> String {
    const COLORS: [&str; 6] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b"];
    let mut series = Vec::new();
    let (mut x0, mut x1) = (f64::INFINITY, f64::NEG_INFINITY);
    for (i, line) in lines.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        for (q, dashed, get) in [
            ("p50", false, (|p: &Percentiles| p.p50_m) as fn(&Percentiles) -> f64),
            ("p99", true, |p| p.p99_m),
        ] {
            series.push(Series {
                name: format!("{} {q}", line.name),
                color,
                dashed,
                points: line.points.iter().map(|(x, p)| (*x, get(p) * 100.0)).collect(),
            });
        }
        for (x, _) in &line.points {
            x0 = x0.min(*x);
            x1 = x1.max(*x);
        }
    }
    if x0.is_finite() {
        series.push(Series {
            name: format!("target {} cm", bound_m * 100.0),
            color: "#888888",
            dashed: true,
            points: vec![(x0, bound_m * 100.0), (x1, bound_m * 100.0)],
        });
    }
    chart(title, x_label, "formation RMSE after transient [cm]", &series)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short() -> Setup {
        Setup { duration_s: Some(14.0), ..Setup::default() }
    }

    #[test]
    fn nearest_rank_percentiles() {
        let ten: Vec<f64> = (1..=10).map(f64::from).collect();
        let p = percentiles(&ten);
        assert_eq!((p.p50_m, p.p99_m, p.n), (5.0, 10.0, 10));
        assert_eq!(percentiles(&[3.0, f64::INFINITY]).p99_m, f64::INFINITY);
        assert!(percentiles(&[]).p50_m.is_nan());
    }

    #[test]
    fn the_delay_is_counted_in_control_steps_and_the_exchange_is_100_hz() {
        let spec = short().spec(ControllerKind::Hinf, 50, jitter(0.2, 1)).expect("spec");
        assert_eq!((spec.delay_steps, spec.exchange_every_steps), (50, 10));
        assert_eq!(spec.link_faults.jitter_frac, 0.2);
    }

    #[test]
    fn more_delay_means_more_formation_error() {
        let setup = short();
        let e = |ms| setup.run(ControllerKind::Hinf, ms, LinkFaults::default()).expect("runs").rmse_m();
        let (e0, e200) = (e(0), e(200));
        assert!(e0 < e200, "0 ms {e0} m, 200 ms {e200} m");
        assert!(e0 < 0.05, "without delay the follower is in place: {e0} m");
    }

    #[test]
    fn the_margin_is_bisected_to_one_millisecond_where_the_error_crosses_the_bound() {
        // A 14 s run has 4 s after the transient; the bound is crossed somewhere above 1 s.
        let setup = short();
        let m = delay_margin(&setup, ControllerKind::Hinf, &[0, 100, 1000], 20_000).expect("margin");
        let (lo, hi) = (m.last_within_ms.expect("0 ms is within"), m.margin_ms.expect("found"));
        assert_eq!(hi - lo, 1, "{m:?}");
        let at = |ms| m.tried.iter().find(|(d, _)| *d == ms).map(|(_, o)| *o).expect("tried");
        assert!(at(lo).within(MARGIN_RMSE_M) && !at(hi).within(MARGIN_RMSE_M), "{m:?}");
        assert!(m.tried.windows(2).all(|w| w[0].0 < w[1].0), "sorted, each delay once: {m:?}");
    }

    #[test]
    fn a_diverged_run_fails_every_bound() {
        assert!(!Outcome::Diverged.within(f64::MAX));
        assert!(Outcome::Rmse(0.1).within(MARGIN_RMSE_M));
    }

    #[test]
    fn loss_makes_error_and_the_same_seed_the_same_error() {
        let setup = short();
        let clean = setup.run(ControllerKind::Hinf, 0, LinkFaults::default()).expect("runs").rmse_m();
        let lossy = |seed| setup.run(ControllerKind::Hinf, 0, loss(0.3, true, seed)).expect("runs").rmse_m();
        let a = lossy(1);
        assert!(a > clean, "30 % bursty loss {a} m, none {clean} m");
        assert_eq!(a, lossy(1));
    }

    #[test]
    fn the_plot_has_both_percentiles_of_every_line_and_the_target() {
        let p = percentiles(&[0.01, 0.02]);
        let lines = [Line { name: "hinf".into(), points: vec![(0.0, p), (10.0, p)] }];
        let svg = plot("delay", "delay [ms]", &lines, 0.2);
        for name in ["hinf p50", "hinf p99", "target 20 cm"] {
            assert!(svg.contains(name), "{name} in {svg}");
        }
    }
}
