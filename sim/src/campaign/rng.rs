//! A counter-based generator: every random number is a pure function of (seed, sample,
//! parameter, draw), so sample `i` is the same whichever thread, worker or machine computes it,
//! and adding a parameter to a campaign never changes the values of the others.
//!
//! The hash is SplitMix64's finaliser applied once per coordinate (Steele, Lea and Flood,
//! "Fast splittable pseudorandom number generators", OOPSLA 2014); it passes BigCrush as a
//! counter-mode generator. Normals come from Box-Muller, whose `ln`, `sqrt` and `cos` are the
//! platform's libm, as the flight core's `sin` and `cos` are: machines that fly the same bits
//! draw the same samples.

/// SplitMix64's increment and finaliser.
fn mix(z: u64) -> u64 {
    let mut z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A stable 64-bit key of a parameter name (FNV-1a), so keys do not depend on table order.
pub fn key(name: &str) -> u64 {
    name.bytes().fold(0xCBF2_9CE4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01B3))
}

/// The random bits of draw `draw` of parameter `param` in sample `sample`.
pub fn bits(seed: u64, sample: u64, param: u64, draw: u64) -> u64 {
    mix(mix(mix(mix(seed) ^ sample) ^ param) ^ draw)
}

/// Uniform on [0, 1), 53 random bits.
pub fn unit(seed: u64, sample: u64, param: u64, draw: u64) -> f64 {
    (bits(seed, sample, param, draw) >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A standard normal from draws `2 attempt` and `2 attempt + 1` (Box-Muller, cosine branch).
pub fn normal(seed: u64, sample: u64, param: u64, attempt: u64) -> f64 {
    let u1 = 1.0 - unit(seed, sample, param, 2 * attempt); // (0, 1]: ln stays finite
    let u2 = unit(seed, sample, param, 2 * attempt + 1);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_depend_on_every_coordinate_and_nothing_else() {
        let a = bits(1, 2, 3, 4);
        assert_eq!(a, bits(1, 2, 3, 4));
        for other in [bits(0, 2, 3, 4), bits(1, 1, 3, 4), bits(1, 2, 2, 4), bits(1, 2, 3, 3)] {
            assert_ne!(a, other);
        }
        assert_ne!(key("mass_factor"), key("inertia_x_factor"));
    }

    #[test]
    fn uniform_and_normal_have_the_right_moments() {
        let n = 200_000u64;
        let (mut s, mut s2, mut lo, mut hi) = (0.0, 0.0, 1.0f64, 0.0f64);
        for i in 0..n {
            let u = unit(7, i, key("x"), 0);
            s += u;
            s2 += u * u;
            lo = lo.min(u);
            hi = hi.max(u);
        }
        let mean = s / n as f64;
        assert!((mean - 0.5).abs() < 0.005, "{mean}");
        assert!((s2 / n as f64 - mean * mean - 1.0 / 12.0).abs() < 0.002);
        assert!(lo >= 0.0 && hi < 1.0 && lo < 1e-4 && hi > 1.0 - 1e-4);
        let (mut s, mut s2) = (0.0, 0.0);
        for i in 0..n {
            let z = normal(7, i, key("y"), 0);
            s += z;
            s2 += z * z;
        }
        assert!((s / n as f64).abs() < 0.01);
        assert!((s2 / n as f64 - 1.0).abs() < 0.02);
    }
}
