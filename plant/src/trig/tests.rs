//! Accuracy against std (glibc's libm on this machine): every case at most one ulp apart, with
//! how often and by how much printed (`cargo test ... trig -- --nocapture`).

use super::*;
use std::f64::consts::FRAC_PI_2;

const SAMPLES: usize = 1_000_000;

/// splitmix64: a seeded stream, the same on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[lo, hi)`.
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
    }

    /// `+-2^e` with `e` uniform in `[lo, hi)`: every scale alike, subnormals included.
    fn log_uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let m = self.uniform(lo, hi).exp2();
        if self.next() & 1 == 0 {
            m
        } else {
            -m
        }
    }

    /// `x` moved by up to `n` ulps either way.
    fn nudge(&mut self, x: f64, n: i64) -> f64 {
        let d = (self.next() % (2 * n as u64 + 1)) as i64 - n;
        f64::from_bits((x.to_bits() as i64 + d) as u64)
    }
}

/// Distance in ulps (representable doubles between them); NaN is 0 from NaN, far from anything.
fn ulps(a: f64, b: f64) -> u64 {
    if a.is_nan() || b.is_nan() {
        return if a.is_nan() && b.is_nan() { 0 } else { u64::MAX };
    }
    let key = |x: f64| {
        let i = x.to_bits() as i64;
        if i < 0 {
            i64::MIN.wrapping_sub(i)
        } else {
            i
        }
    };
    key(a).abs_diff(key(b))
}

/// How one function compares with std over one set of arguments.
#[derive(Default)]
struct Tally {
    n: usize,
    differ: usize,
    max_ulps: u64,
    worst_x: f64,
}

impl Tally {
    fn add(&mut self, x: f64, got: f64, want: f64) {
        let u = ulps(got, want);
        self.n += 1;
        self.differ += usize::from(u > 0);
        if u > self.max_ulps {
            (self.max_ulps, self.worst_x) = (u, x);
        }
    }

    fn report(&self, what: &str) {
        let pct = 100.0 * self.differ as f64 / self.n.max(1) as f64;
        eprintln!(
            "{what}: {} arguments, {} differ from std ({pct:.3} %), max {} ulp (at {:e})",
            self.n, self.differ, self.max_ulps, self.worst_x
        );
        assert!(self.max_ulps <= 1, "{what}: {} ulps from std at {:e}", self.max_ulps, self.worst_x);
    }
}

/// Sine, cosine and the identities over `xs`.
fn check_sin_cos(what: &str, xs: impl Iterator<Item = f64>) {
    let (mut sin, mut cos) = (Tally::default(), Tally::default());
    for x in xs {
        let (s, c) = sin_cos(x);
        let (ws, wc) = x.sin_cos();
        sin.add(x, s, ws);
        cos.add(x, c, wc);
        if x.is_finite() {
            assert!((s * s + c * c - 1.0).abs() <= 4.0 * f64::EPSILON, "sin^2 + cos^2 at {x:e}");
        }
        let (ns, nc) = sin_cos(-x);
        assert_eq!(ulps(ns, -s), 0, "odd sine at {x:e}");
        assert_eq!(ulps(nc, c), 0, "even cosine at {x:e}");
    }
    sin.report(&format!("sin, {what}"));
    cos.report(&format!("cos, {what}"));
}

fn check_asin(what: &str, xs: impl Iterator<Item = f64>) {
    let mut t = Tally::default();
    for x in xs {
        let y = asin(x);
        t.add(x, y, x.asin());
        assert_eq!(ulps(asin(-x), -y), 0, "odd asin at {x:e}");
    }
    t.report(&format!("asin, {what}"));
}

#[test]
fn sin_cos_of_attitude_angles() {
    let mut rng = Rng(1);
    check_sin_cos("|x| < 1", (0..SAMPLES).map(|_| rng.uniform(-1.0, 1.0)));
}

#[test]
fn sin_cos_of_headings() {
    let mut rng = Rng(2);
    check_sin_cos("|x| < 100", (0..SAMPLES).map(|_| rng.uniform(-100.0, 100.0)));
}

#[test]
fn sin_cos_up_to_the_bound() {
    let mut rng = Rng(3);
    check_sin_cos("|x| < 2^19 pi/2", (0..SAMPLES).map(|_| rng.uniform(-SIN_COS_BOUND, SIN_COS_BOUND)));
}

#[test]
fn sin_cos_next_to_multiples_of_half_pi() {
    // Where the reduction cancels most: n pi/2 rounded, then a few ulps either way.
    let mut rng = Rng(4);
    let xs: Vec<f64> = (0..SAMPLES)
        .map(|_| {
            let n = (rng.next() % (1 << 19)) as f64 + 1.0;
            rng.nudge(n * FRAC_PI_2, 8)
        })
        .collect();
    check_sin_cos("n pi/2 +- 8 ulp", xs.into_iter());
}

#[test]
fn sin_cos_of_tiny_and_subnormal_arguments() {
    let mut rng = Rng(5);
    check_sin_cos("|x| = 2^(-1074..0)", (0..SAMPLES).map(|_| rng.log_uniform(-1074.0, 0.0)));
}

#[test]
fn sin_cos_special_and_huge_values_are_stds() {
    let huge = [SIN_COS_BOUND.next_up(), 1e6, 3e9, 1e22, 1e300, f64::MAX, f64::INFINITY, f64::NAN];
    for x in huge.into_iter().flat_map(|x| [x, -x]) {
        let (s, c) = sin_cos(x);
        let (ws, wc) = x.sin_cos();
        assert_eq!((ulps(s, ws), ulps(c, wc)), (0, 0), "{x:e}");
    }
    assert_eq!(sin_cos(0.0).0.to_bits(), 0.0f64.to_bits());
    assert_eq!(sin_cos(-0.0).0.to_bits(), (-0.0f64).to_bits());
    assert_eq!(sin_cos(-0.0).1, 1.0);
    let tiniest = f64::from_bits(1);
    assert_eq!(sin_cos(tiniest), (tiniest, 1.0));
    assert_eq!(sin_cos(SIN_COS_BOUND), SIN_COS_BOUND.sin_cos());
}

#[test]
fn lanes_equal_the_scalar_form_bit_for_bit() {
    let mut rng = Rng(6);
    for _ in 0..10_000 {
        let mut x: [f64; 8] = core::array::from_fn(|_| rng.uniform(-10.0, 10.0));
        if rng.next().is_multiple_of(4) {
            // Some blocks take the fallback in one lane.
            x[(rng.next() % 8) as usize] = [1e9, f64::NAN, f64::INFINITY][(rng.next() % 3) as usize];
        }
        let (s, c) = sin_cos_lanes(&x);
        let a = asin_lanes(&x.map(|v| v / 10.0));
        for i in 0..8 {
            let (ws, wc) = sin_cos(x[i]);
            assert_eq!((s[i].to_bits(), c[i].to_bits()), (ws.to_bits(), wc.to_bits()), "{:e}", x[i]);
            assert_eq!(a[i].to_bits(), asin(x[i] / 10.0).to_bits());
        }
    }
}

#[test]
fn asin_over_its_domain() {
    let mut rng = Rng(7);
    check_asin("[-1, 1]", (0..SAMPLES).map(|_| rng.uniform(-1.0, 1.0)));
}

#[test]
fn asin_next_to_one_and_zero() {
    let mut rng = Rng(8);
    let near_one = (0..SAMPLES).map(|_| 1.0 - rng.log_uniform(-53.0, -1.0).abs());
    check_asin("1 - 2^(-53..-1)", near_one);
    let mut rng = Rng(9);
    check_asin("|x| = 2^(-1074..-1)", (0..SAMPLES).map(|_| rng.log_uniform(-1074.0, -1.0)));
}

#[test]
fn asin_across_its_case_boundaries() {
    let mut rng = Rng(10);
    let xs: Vec<f64> =
        (0..SAMPLES).map(|i| rng.nudge(if i % 2 == 0 { 0.5 } else { ASIN_NEAR_ONE }, 1 << 20)).collect();
    check_asin("0.5 and 0.975 +- 2^20 ulp", xs.into_iter());
}

#[test]
fn asin_special_values_are_libms() {
    for x in [0.0, -0.0, 1.0, -1.0, 0.5, -0.5, f64::from_bits(1)] {
        assert_eq!(asin(x).to_bits(), x.asin().to_bits(), "{x:e}");
    }
    assert_eq!(asin(1.0), FRAC_PI_2);
    for x in [1.0f64.next_up(), 2.0, 1e300, f64::INFINITY, f64::NAN] {
        assert!(asin(x).is_nan() && asin(-x).is_nan(), "{x:e}");
    }
}
