//! What a campaign's numbers add up to: quantiles, success rates, paired win rates with
//! Wilson intervals, and a sensitivity ranking (Spearman's rho of each parameter against each
//! controller's error).
//!
//! Quantiles and ranks need every sample, so the summary keeps each sample's drawn values and
//! flight metrics: `8 P + 40 C` bytes per sample for `P` sampled parameters and `C`
//! controllers (about 300 bytes with 20 parameters and 2 controllers: 3 MB for 10,000 samples,
//! 300 MB for a million). The per-sample rows themselves stream to the CSV as they arrive.

use super::config::Campaign;
use super::eval::{FlightMetrics, SampleOutcome};
use crate::mission::ControllerKind;

/// 95 % two-sided normal quantile.
const Z95: f64 = 1.959_963_984_540_054;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stats {
    /// Finite values counted; `infinite` of the others were infinite (never recovered).
    pub n: usize,
    pub infinite: usize,
    pub mean: f64,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub max: f64,
}

/// Nearest-rank quantile of sorted values (`q` in (0, 1]).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Statistics of `xs`: NaN (not measured) is left out; infinities count as the worst values
/// in the quantiles and are reported apart.
pub fn stats(xs: impl Iterator<Item = f64>) -> Stats {
    let mut v: Vec<f64> = xs.filter(|x| !x.is_nan()).collect();
    v.sort_by(f64::total_cmp);
    let infinite = v.iter().filter(|x| x.is_infinite()).count();
    let finite = &v[..v.len() - infinite];
    let mean = if finite.is_empty() { f64::NAN } else { finite.iter().sum::<f64>() / finite.len() as f64 };
    Stats {
        n: finite.len(),
        infinite,
        mean,
        p50: quantile(&v, 0.5),
        p90: quantile(&v, 0.9),
        p99: quantile(&v, 0.99),
        max: v.last().copied().unwrap_or(f64::NAN),
    }
}

/// A proportion with its 95 % Wilson score interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rate {
    pub rate: f64,
    pub lo: f64,
    pub hi: f64,
    pub n: usize,
}

pub fn wilson(successes: f64, n: usize) -> Rate {
    if n == 0 {
        return Rate { rate: f64::NAN, lo: f64::NAN, hi: f64::NAN, n };
    }
    let nf = n as f64;
    let p = successes / nf;
    let z2 = Z95 * Z95;
    let centre = (p + z2 / (2.0 * nf)) / (1.0 + z2 / nf);
    let half = Z95 / (1.0 + z2 / nf) * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt();
    Rate { rate: p, lo: (centre - half).max(0.0), hi: (centre + half).min(1.0), n }
}

/// Average ranks (1-based), ties sharing the mean of their ranks.
fn ranks(xs: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..xs.len()).collect();
    idx.sort_by(|&a, &b| xs[a].total_cmp(&xs[b]));
    let mut r = vec![0.0; xs.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && xs[idx[j + 1]] == xs[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}

/// Spearman's rank correlation; NaN when either side is constant.
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    let (rx, ry) = (ranks(x), ranks(y));
    let n = rx.len() as f64;
    let (mx, my) = (rx.iter().sum::<f64>() / n, ry.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in rx.iter().zip(&ry) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if sxx == 0.0 || syy == 0.0 {
        f64::NAN
    } else {
        sxy / (sxx * syy).sqrt()
    }
}

/// Every sample's values and metrics, kept for the quantiles and ranks.
pub struct Summary {
    pub controllers: Vec<ControllerKind>,
    pub param_names: Vec<&'static str>,
    pub param_bounds: Vec<(f64, f64)>,
    pub rmse_bound_m: f64,
    pub min_separation_m: Option<f64>,
    values: Vec<f64>,
    flights: Vec<FlightMetrics>,
}

/// The error a flight counts with: its RMSE, infinite when it went non-finite or was not
/// measured, so such a flight loses every comparison and fails every bound.
fn error_of(f: &FlightMetrics) -> f64 {
    if f.finite && !f.rmse_m.is_nan() {
        f.rmse_m
    } else {
        f64::INFINITY
    }
}

impl Summary {
    pub fn new(c: &Campaign) -> Self {
        Self {
            controllers: c.controllers.clone(),
            param_names: c.param_names(),
            param_bounds: c.params.iter().map(|(_, d)| d.bounds()).collect(),
            rmse_bound_m: c.rmse_bound_m,
            min_separation_m: c.min_separation_m,
            values: Vec::new(),
            flights: Vec::new(),
        }
    }

    pub fn add(&mut self, o: &SampleOutcome) {
        self.values.extend(&o.values);
        self.flights.extend(&o.flights);
    }

    pub fn samples(&self) -> usize {
        self.flights.len() / self.controllers.len()
    }

    pub fn flights(&self, c: usize) -> impl Iterator<Item = &FlightMetrics> + '_ {
        self.flights.iter().skip(c).step_by(self.controllers.len())
    }

    pub fn param(&self, p: usize) -> impl Iterator<Item = f64> + '_ {
        self.values.iter().skip(p).step_by(self.param_names.len().max(1)).copied()
    }

    pub fn errors(&self, c: usize) -> Vec<f64> {
        self.flights(c).map(error_of).collect()
    }

    pub fn succeeded(&self, f: &FlightMetrics) -> bool {
        error_of(f) <= self.rmse_bound_m && self.min_separation_m.is_none_or(|b| f.min_separation_m >= b)
    }

    pub fn success(&self, c: usize) -> Rate {
        let ok = self.flights(c).filter(|f| self.succeeded(f)).count();
        wilson(ok as f64, self.samples())
    }

    /// How often controller `a` has the smaller error than `b` in the same world (ties
    /// count half).
    pub fn wins(&self, a: usize, b: usize) -> Rate {
        let (ea, eb) = (self.errors(a), self.errors(b));
        let w: f64 = ea
            .iter()
            .zip(&eb)
            .map(|(x, y)| {
                if x < y {
                    1.0
                } else if x == y {
                    0.5
                } else {
                    0.0
                }
            })
            .sum();
        wilson(w, ea.len())
    }

    /// Spearman's rho of every parameter against controller `c`'s error.
    pub fn sensitivity(&self, c: usize) -> Vec<f64> {
        let e = self.errors(c);
        (0..self.param_names.len()).map(|p| spearman(&self.param(p).collect::<Vec<_>>(), &e)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_nearest_rank_and_skip_unmeasured_values() {
        let s = stats((1..=100).map(f64::from).chain([f64::NAN]));
        assert_eq!((s.n, s.p50, s.p90, s.p99, s.max), (100, 50.0, 90.0, 99.0, 100.0));
        assert_eq!(s.mean, 50.5);
        let s = stats([1.0, f64::INFINITY].into_iter());
        assert_eq!((s.n, s.infinite, s.mean, s.max), (1, 1, 1.0, f64::INFINITY));
    }

    #[test]
    fn wilson_interval_matches_the_textbook() {
        // 8 of 10: Wilson 95 % interval [0.490, 0.943].
        let r = wilson(8.0, 10);
        assert!((r.lo - 0.4902).abs() < 1e-3 && (r.hi - 0.9433).abs() < 1e-3, "{r:?}");
        assert_eq!(wilson(0.0, 5).lo, 0.0);
    }

    #[test]
    fn spearman_sees_monotone_relations_and_ties() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(spearman(&x, &[1.0, 4.0, 9.0, 16.0, 25.0]), 1.0);
        assert_eq!(spearman(&x, &[5.0, 4.0, 3.0, 2.0, 1.0]), -1.0);
        assert!(spearman(&x, &[1.0; 5]).is_nan());
        assert_eq!(ranks(&[3.0, 1.0, 3.0]), vec![2.5, 1.0, 2.5]);
    }
}
