//! `sin_cos` and `asin` of the flight core, in pure Rust and without branches, so a lane loop
//! over them vectorises and the batched core (`sim::batch`) computes, lane by lane, the bits
//! the scalar step computes.
//!
//! Both are FreeBSD msun's algorithms (fdlibm), each case evaluated and the right one selected:
//! - [`sin_cos`]: the argument reduced by `pi/2` as `__rem_pio2`'s medium path does (a
//!   three-part `pi/2`, the quadrant from the `1.5 * 2^52` rounding trick; its second round
//!   always, its third where the first two cancelled), then `__kernel_sin` and `__kernel_cos`
//!   (minimax polynomials on `|x| <= pi/4`, under one ulp) swapped and negated by quadrant.
//!   Arguments beyond [`SIN_COS_BOUND`], NaN and infinities are std's `f64::sin_cos`.
//! - [`asin`]: `e_asin.c`'s rational approximation, on `x^2` for `|x| < 0.5` and on
//!   `(1 - |x|) / 2` with a square root above (two forms, split at 0.975); one rational
//!   evaluation serves every case. NaN beyond `[-1, 1]`, exact at 0 and `+-pi/2` at `+-1`.
//!
//! The lane forms ([`sin_cos_lanes`], [`asin_lanes`]) are the definitions; the scalar forms are
//! them on one lane, so there is one source of truth. Nothing here is contracted into an FMA
//! (Rust never fuses `a * b + c`), so the results are the same on every instruction set.
//! Measured against std (glibc) in the tests below: at most one ulp apart.

/// `|x|` above which [`sin_cos`] is std's: `2^19 * pi/2`, inside the range where the
/// reduction's quadrant fits the rounding trick and three parts of `pi/2` suffice.
pub const SIN_COS_BOUND: f64 = 524_288.0 * std::f64::consts::FRAC_PI_2;

// __rem_pio2: 2/pi and pi/2 in three parts (the first 33 bits of each, the rest in the next).
const INV_PIO2: f64 = f64::from_bits(0x3FE4_5F30_6DC9_C883);
const PIO2_1: f64 = f64::from_bits(0x3FF9_21FB_5440_0000);
const PIO2_2: f64 = f64::from_bits(0x3DD0_B461_1A60_0000);
const PIO2_2T: f64 = f64::from_bits(0x3BA3_198A_2E03_7073);
const PIO2_3: f64 = f64::from_bits(0x3BA3_198A_2E00_0000);
const PIO2_3T: f64 = f64::from_bits(0x397B_839A_2520_49C1);
/// `1.5 * 2^52`: adding and subtracting it rounds to the nearest integer.
const TO_INT: f64 = 6_755_399_441_055_744.0;

// __kernel_sin, __kernel_cos.
const S1: f64 = f64::from_bits(0xBFC5_5555_5555_5549);
const S2: f64 = f64::from_bits(0x3F81_1111_1110_F8A6);
const S3: f64 = f64::from_bits(0xBF2A_01A0_19C1_61D5);
const S4: f64 = f64::from_bits(0x3EC7_1DE3_57B1_FE7D);
const S5: f64 = f64::from_bits(0xBE5A_E5E6_8A2B_9CEB);
const S6: f64 = f64::from_bits(0x3DE5_D93A_5ACF_D57C);
const C1: f64 = f64::from_bits(0x3FA5_5555_5555_554C);
const C2: f64 = f64::from_bits(0xBF56_C16C_16C1_5177);
const C3: f64 = f64::from_bits(0x3EFA_01A0_19CB_1590);
const C4: f64 = f64::from_bits(0xBE92_7E4F_809C_52AD);
const C5: f64 = f64::from_bits(0x3E21_EE9E_BDB4_B1C4);
const C6: f64 = f64::from_bits(0xBDA8_FAE9_BE88_38D4);

// e_asin.c.
const PIO2_HI: f64 = f64::from_bits(0x3FF9_21FB_5444_2D18);
const PIO2_LO: f64 = f64::from_bits(0x3C91_A626_3314_5C07);
const PIO4_HI: f64 = f64::from_bits(0x3FE9_21FB_5444_2D18);
const PS0: f64 = f64::from_bits(0x3FC5_5555_5555_5555);
const PS1: f64 = f64::from_bits(0xBFD4_D612_03EB_6F7D);
const PS2: f64 = f64::from_bits(0x3FC9_C155_0E88_4455);
const PS3: f64 = f64::from_bits(0xBFA4_8228_B568_8F3B);
const PS4: f64 = f64::from_bits(0x3F49_EFE0_7501_B288);
const PS5: f64 = f64::from_bits(0x3F02_3DE1_0DFD_F709);
const QS1: f64 = f64::from_bits(0xC003_3A27_1C8A_2D4B);
const QS2: f64 = f64::from_bits(0x4000_2AE5_9C59_8AC8);
const QS3: f64 = f64::from_bits(0xBFE6_066C_1B8D_0159);
const QS4: f64 = f64::from_bits(0x3FB3_B8C5_B12E_9282);
/// e_asin.c's `0x3FEF3333` high-word threshold (about 0.975) as a double.
const ASIN_NEAR_ONE: f64 = f64::from_bits(0x3FEF_3333_0000_0000);

/// Sine and cosine of `x` (radians).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    let ([s], [c]) = sin_cos_lanes(&[x]);
    (s, c)
}

/// Arcsine of `x` in `[-pi/2, pi/2]`; NaN outside `[-1, 1]`.
#[inline]
pub fn asin(x: f64) -> f64 {
    let [y] = asin_lanes(&[x]);
    y
}

/// [`sin_cos`] of every element: the kernel in one lane loop, then std's for the elements past
/// [`SIN_COS_BOUND`] (or not finite), after one test of all of them.
#[inline(always)]
pub fn sin_cos_lanes<const N: usize>(x: &[f64; N]) -> ([f64; N], [f64; N]) {
    let (mut s, mut c) = ([0.0; N], [0.0; N]);
    let mut outside = [false; N];
    for i in 0..N {
        (s[i], c[i]) = sin_cos_kernel(x[i]);
        outside[i] = x[i].is_nan() || x[i].abs() > SIN_COS_BOUND;
    }
    if outside.contains(&true) {
        for i in (0..N).filter(|&i| outside[i]) {
            (s[i], c[i]) = x[i].sin_cos();
        }
    }
    (s, c)
}

/// [`asin`] of every element.
#[inline(always)]
pub fn asin_lanes<const N: usize>(x: &[f64; N]) -> [f64; N] {
    // A loop, not `x.map(..)`: `map` goes through an out-of-line `try_map` that is not
    // vectorised (17 % of the batched step's profile when it was).
    let mut y = [0.0; N];
    for (y, &x) in y.iter_mut().zip(x) {
        *y = asin_kernel(x);
    }
    y
}

/// Biased exponent of `x`.
#[inline(always)]
fn exponent(x: f64) -> i64 {
    ((x.to_bits() >> 52) & 0x7ff) as i64
}

/// `__rem_pio2`'s medium path and the kernels, branch-free, for `|x| <= SIN_COS_BOUND`
/// (elsewhere a number without meaning, never a panic).
#[inline(always)]
fn sin_cos_kernel(x: f64) -> (f64, f64) {
    let shifted = x * INV_PIO2 + TO_INT;
    let f_n = shifted - TO_INT;
    let quadrant = shifted.to_bits() & 3;
    // First round: x - n * pio2_1 is exact (33-bit pio2_1, n under 2^20). Second round, always
    // (fdlibm takes it after a cancellation only; elsewhere it is exact and only adds bits):
    // pio2_1t = pio2_2 + pio2_2t, with the rounding error of the subtraction carried in `w`.
    let r1 = x - f_n * PIO2_1;
    let w = f_n * PIO2_2;
    let r2 = r1 - w;
    let w2 = f_n * PIO2_2T - ((r1 - r2) - w);
    let y2 = r2 - w2;
    // Third round where the result lost more than 49 bits to cancellation.
    let w = f_n * PIO2_3;
    let r3 = r2 - w;
    let w3 = f_n * PIO2_3T - ((r2 - r3) - w);
    let y3 = r3 - w3;
    let third = exponent(x) - exponent(y2) > 49;
    let (r, w, y0) = if third { (r3, w3, y3) } else { (r2, w2, y2) };
    let y1 = (r - y0) - w;
    let (ks, kc) = (kernel_sin(y0, y1), kernel_cos(y0, y1));
    let (s, c) = if quadrant & 1 == 0 { (ks, kc) } else { (kc, ks) };
    let s = if quadrant & 2 == 0 { s } else { -s };
    let c = if (quadrant + 1) & 2 == 0 { c } else { -c };
    (s, c)
}

/// `__kernel_sin(x, y, 1)`: the sine of `x + y`, `|x + y| <= pi/4`, `|y|` under an ulp of `x`.
#[inline(always)]
fn kernel_sin(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    let v = z * x;
    x - ((z * (0.5 * y - v * r) - y) - v * S1)
}

/// `__kernel_cos(x, y)`: the cosine of `x + y`.
#[inline(always)]
fn kernel_cos(x: f64, y: f64) -> f64 {
    let z = x * x;
    let w = z * z;
    let r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    w + (((1.0 - w) - hz) + (z * r - x * y))
}

/// `__ieee754_asin`, its three cases evaluated on one rational approximation and selected.
#[inline(always)]
fn asin_kernel(x: f64) -> f64 {
    let ax = x.abs();
    let small = ax < 0.5;
    // |x| < 0.5: R(x^2); above: R(t) with t = (1 - |x|) / 2, asin |x| = pi/2 - 2 asin sqrt(t).
    let t = if small { x * x } else { (1.0 - ax) * 0.5 };
    let p = t * (PS0 + t * (PS1 + t * (PS2 + t * (PS3 + t * (PS4 + t * PS5)))));
    let q = 1.0 + t * (QS1 + t * (QS2 + t * (QS3 + t * QS4)));
    let rat = p / q;
    let below_half = x + x * rat;
    let s = t.sqrt();
    let near_one = PIO2_HI - (2.0 * (s + s * rat) - PIO2_LO);
    // 0.5 <= |x| < 0.975: sqrt(t) split into a 21-bit head and a tail `c`.
    let head = f64::from_bits(s.to_bits() & 0xFFFF_FFFF_0000_0000);
    let c = (t - head * head) / (s + head);
    let pp = 2.0 * s * rat - (PIO2_LO - 2.0 * c);
    let qq = PIO4_HI - 2.0 * head;
    let middle = PIO4_HI - (pp - qq);
    let big = if ax >= ASIN_NEAR_ONE { near_one } else { middle };
    let big = if x < 0.0 { -big } else { big };
    // NaN in, or |x| > 1 (sqrt of a negative t): NaN out, as libm.
    if small {
        below_half
    } else {
        big
    }
}

#[cfg(test)]
mod tests;
