//! Distributions of the sampled parameters: each bounded, checked against its parameter's
//! documented range before anything runs, and drawn from the counter-based generator.

use super::rng;
use serde::{Deserialize, Serialize};

/// How one parameter is drawn. In TOML: `{ uniform = [lo, hi] }`,
/// `{ normal = { mean = m, sd = s, min = a, max = b } }`, `{ choice = [x, y, ...] }` or
/// `{ fixed = x }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum Dist {
    Uniform([f64; 2]),
    /// A normal truncated to `[min, max]` by rejection.
    Normal(Normal),
    /// One of the values, each equally likely.
    Choice(Vec<f64>),
    Fixed(f64),
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normal {
    pub mean: f64,
    pub sd: f64,
    pub min: f64,
    pub max: f64,
}

/// The most values a `choice` may list.
pub const MAX_CHOICES: usize = 1024;
/// Rejection attempts of a truncated normal before it takes the nearer bound. With the
/// interval required to contain the mean, each attempt is accepted with probability at least
/// that of a one-sided interval of width `(max - min) / 2`, so the cap is only reached for
/// intervals far narrower than the standard deviation (where clamping is what one wants).
pub const MAX_NORMAL_ATTEMPTS: u64 = 64;

impl Dist {
    /// The smallest and largest value the distribution can produce.
    pub fn bounds(&self) -> (f64, f64) {
        match self {
            Dist::Uniform([lo, hi]) => (*lo, *hi),
            Dist::Normal(n) => (n.min, n.max),
            Dist::Choice(v) => {
                v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(*x), b.max(*x)))
            }
            Dist::Fixed(x) => (*x, *x),
        }
    }

    /// Whether the distribution is well formed (finite, ordered, non-empty); the reason if not.
    pub fn check(&self) -> Result<(), String> {
        let finite = |xs: &[f64]| xs.iter().all(|x| x.is_finite());
        match self {
            Dist::Uniform([lo, hi]) if !(finite(&[*lo, *hi]) && lo <= hi) => {
                Err(format!("uniform needs finite lo <= hi, got [{lo}, {hi}]"))
            }
            Dist::Normal(n) if !finite(&[n.mean, n.sd, n.min, n.max]) || n.sd <= 0.0 => {
                Err(format!("normal needs finite values and sd > 0, got {n:?}"))
            }
            Dist::Normal(n) if !(n.min <= n.mean && n.mean <= n.max) => Err(format!(
                "normal needs min <= mean <= max, got min {}, mean {}, max {}",
                n.min, n.mean, n.max
            )),
            Dist::Choice(v) if v.is_empty() || v.len() > MAX_CHOICES || !finite(v) => {
                Err(format!("choice needs 1 to {MAX_CHOICES} finite values, got {} values", v.len()))
            }
            Dist::Fixed(x) if !x.is_finite() => Err(format!("fixed needs a finite value, got {x}")),
            _ => Ok(()),
        }
    }

    /// The value of this parameter (key `param`) in sample `sample`.
    pub fn draw(&self, seed: u64, sample: u64, param: u64) -> f64 {
        match self {
            Dist::Uniform([lo, hi]) => lo + (hi - lo) * rng::unit(seed, sample, param, 0),
            Dist::Normal(n) => {
                for attempt in 0..MAX_NORMAL_ATTEMPTS {
                    let x = n.mean + n.sd * rng::normal(seed, sample, param, attempt);
                    if (n.min..=n.max).contains(&x) {
                        return x;
                    }
                }
                let x = n.mean + n.sd * rng::normal(seed, sample, param, 0);
                x.clamp(n.min, n.max)
            }
            Dist::Choice(v) => {
                let i = (rng::unit(seed, sample, param, 0) * v.len() as f64) as usize;
                v[i.min(v.len() - 1)]
            }
            Dist::Fixed(x) => *x,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_stay_in_bounds_and_follow_the_distribution() {
        let u = Dist::Uniform([0.7, 1.3]);
        let n = Dist::Normal(Normal { mean: 1.0, sd: 0.2, min: 0.9, max: 1.5 });
        let c = Dist::Choice(vec![0.0, 10.0, 50.0]);
        let mut seen = [0usize; 3];
        let mut below_mean = 0;
        for i in 0..20_000 {
            let x = u.draw(3, i, 11);
            assert!((0.7..=1.3).contains(&x));
            let y = n.draw(3, i, 12);
            assert!((0.9..=1.5).contains(&y));
            below_mean += usize::from(y < 1.0);
            let z = c.draw(3, i, 13);
            seen[[0.0, 10.0, 50.0].iter().position(|v| *v == z).expect("a listed value")] += 1;
        }
        assert!(seen.iter().all(|&s| (6_000..7_400).contains(&s)), "{seen:?}");
        // P(0.9 < X < 1) / P(0.9 < X < 1.5) for N(1, 0.2): 0.1915 / 0.6853 = 0.279.
        assert!((5_200..6_000).contains(&below_mean), "{below_mean}");
        assert_eq!(Dist::Fixed(2.5).draw(1, 2, 3), 2.5);
    }

    #[test]
    fn malformed_distributions_say_what_is_wrong() {
        assert!(Dist::Uniform([2.0, 1.0]).check().expect_err("order").contains("lo <= hi"));
        let n = Normal { mean: 0.0, sd: 1.0, min: 0.5, max: 1.0 };
        assert!(Dist::Normal(n).check().expect_err("mean outside").contains("min <= mean"));
        assert!(Dist::Normal(Normal { sd: 0.0, ..n }).check().expect_err("sd").contains("sd > 0"));
        assert!(Dist::Choice(vec![]).check().is_err());
        assert!(Dist::Fixed(f64::NAN).check().is_err());
        assert!(Dist::Uniform([0.0, 1.0]).check().is_ok());
    }
}
