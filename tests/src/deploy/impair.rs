//! netem's packet impairments as a pure decision per packet: the model behind `link-netem`
//! (`tests/src/bin/link-netem.rs`), which applies it to a host's real packets through the
//! kernel's NFQUEUE on kernels without `sch_netem` (this one has `nfnetlink_queue` and
//! iptables' `NFQUEUE` target, but no netem and no modprobe).
//!
//! A [`Spec`] is written as `tc qdisc ... netem` takes it (the subset [`super::faults::Netem`]
//! produces): `delay 20ms 4ms`, `loss random 10%` (or `loss 10%`), `loss gemodel P R 1-H 1-K`,
//! `duplicate 1%`, `reorder 5%`. An [`Impairment`] turns each packet into a [`Fate`]: dropped,
//! or sent at a time, once or twice. Like netem:
//! - the delay is `delay +- jitter` (uniform); packets leave in the order they came, except
//! - a reordered packet (`reorder`) leaves at once, ahead of the delayed ones before it;
//! - Gilbert-Elliott loss moves between a good and a bad state per packet (`P` good -> bad,
//!   `R` bad -> good) and loses a packet with `1-H` in the bad state and `1-K` in the good one,
//!   judged in the state the packet found (netem's `loss_gilb_ell`).

use std::fmt;
use std::str::FromStr;

use super::scenarios::Rng;

/// How packets are lost. Probabilities are fractions (0..=1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PacketLoss {
    Random { p: f64 },
    GilbertElliott { p: f64, r: f64, bad_loss: f64, good_loss: f64 },
}

/// One impairment; the default passes every packet at once.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Spec {
    pub delay_us: u64,
    pub jitter_us: u64,
    pub loss: Option<PacketLoss>,
    pub duplicate: f64,
    pub reorder: f64,
}

/// Why a spec was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SpecError(pub String);

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SpecError {}

fn fraction(word: Option<&str>, what: &str) -> Result<f64, SpecError> {
    let word = word.ok_or_else(|| SpecError(format!("{what} needs a percentage")))?;
    let pct: f64 = word
        .strip_suffix('%')
        .unwrap_or(word)
        .parse()
        .map_err(|_| SpecError(format!("{what} {word:?} is not a percentage")))?;
    if !(0.0..=100.0).contains(&pct) {
        return Err(SpecError(format!("{what} {word} is not within 0..100 %")));
    }
    Ok(pct / 100.0)
}

fn micros(word: &str, what: &str) -> Result<u64, SpecError> {
    let (number, scale) = if let Some(n) = word.strip_suffix("us") {
        (n, 1.0)
    } else if let Some(n) = word.strip_suffix("ms") {
        (n, 1e3)
    } else if let Some(n) = word.strip_suffix('s') {
        (n, 1e6)
    } else {
        // tc's default unit is microseconds.
        (word, 1.0)
    };
    let v: f64 = number.parse().map_err(|_| SpecError(format!("{what} {word:?} is not a time")))?;
    // At most 60 s: a test's delay, not a parking place for packets.
    if !(0.0..=60e6).contains(&(v * scale)) {
        return Err(SpecError(format!("{what} {word} is not within 0..60 s")));
    }
    Ok((v * scale).round() as u64)
}

impl FromStr for Spec {
    type Err = SpecError;

    fn from_str(text: &str) -> Result<Self, SpecError> {
        let mut spec = Self::default();
        let words: Vec<&str> = text.split_whitespace().collect();
        let mut i = 0;
        let is_number = |w: Option<&&str>| w.is_some_and(|w| w.starts_with(|c: char| c.is_ascii_digit()));
        while i < words.len() {
            match words[i] {
                "delay" => {
                    let d = words.get(i + 1).ok_or_else(|| SpecError("delay needs a time".into()))?;
                    spec.delay_us = micros(d, "delay")?;
                    i += 2;
                    if is_number(words.get(i)) {
                        spec.jitter_us = micros(words[i], "jitter")?;
                        i += 1;
                    }
                }
                "loss" => {
                    i += 1;
                    match words.get(i).copied() {
                        Some("random") => {
                            spec.loss =
                                Some(PacketLoss::Random { p: fraction(words.get(i + 1).copied(), "loss")? });
                            i += 2;
                        }
                        Some("gemodel") => {
                            // netem's defaults for what is left out: R = 1 - P, 1-H = 100 %, 1-K = 0 %.
                            let mut next = |what: &str| {
                                i += 1;
                                if is_number(words.get(i)) {
                                    fraction(words.get(i).copied(), what).map(Some)
                                } else {
                                    i -= 1;
                                    Ok(None)
                                }
                            };
                            let p = next("p")?.ok_or_else(|| SpecError("gemodel needs P".into()))?;
                            let r = next("r")?.unwrap_or(1.0 - p);
                            let bad_loss = next("1-h")?.unwrap_or(1.0);
                            let good_loss = next("1-k")?.unwrap_or(0.0);
                            spec.loss = Some(PacketLoss::GilbertElliott { p, r, bad_loss, good_loss });
                            i += 1;
                        }
                        word => {
                            spec.loss = Some(PacketLoss::Random { p: fraction(word, "loss")? });
                            i += 1;
                        }
                    }
                }
                "duplicate" => {
                    spec.duplicate = fraction(words.get(i + 1).copied(), "duplicate")?;
                    i += 2;
                }
                "reorder" => {
                    spec.reorder = fraction(words.get(i + 1).copied(), "reorder")?;
                    i += 2;
                }
                other => {
                    return Err(SpecError(format!(
                        "{other:?} is not emulated (delay, loss, duplicate, reorder are)"
                    )))
                }
            }
        }
        Ok(spec)
    }
}

/// What happens to one packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fate {
    Drop,
    /// Sent at `at_us` (the clock [`Impairment::fate`] is given), a second copy with it if `twice`.
    Send {
        at_us: u64,
        twice: bool,
    },
}

/// A [`Spec`] in force, with its random stream and loss state.
#[derive(Debug, Clone)]
pub struct Impairment {
    spec: Spec,
    rng: Rng,
    bad: bool,
    /// When the latest in-order packet leaves: no later packet leaves before it.
    last_us: u64,
}

impl Impairment {
    #[must_use]
    pub fn new(spec: Spec, seed: u64) -> Self {
        Self { spec, rng: Rng::new(seed), bad: false, last_us: 0 }
    }

    /// Puts `spec` in force for the packets from now on (the loss state starts good again).
    pub fn set(&mut self, spec: Spec) {
        self.spec = spec;
        self.bad = false;
    }

    #[must_use]
    pub fn spec(&self) -> &Spec {
        &self.spec
    }

    fn lost(&mut self) -> bool {
        match self.spec.loss {
            None => false,
            Some(PacketLoss::Random { p }) => self.rng.uniform(0.0, 1.0) < p,
            Some(PacketLoss::GilbertElliott { p, r, bad_loss, good_loss }) => {
                let (switch, loss) = if self.bad { (r, bad_loss) } else { (p, good_loss) };
                if self.rng.uniform(0.0, 1.0) < switch {
                    self.bad = !self.bad;
                }
                self.rng.uniform(0.0, 1.0) < loss
            }
        }
    }

    /// The fate of a packet that arrives at `now_us`.
    pub fn fate(&mut self, now_us: u64) -> Fate {
        if self.lost() {
            return Fate::Drop;
        }
        let twice = self.spec.duplicate > 0.0 && self.rng.uniform(0.0, 1.0) < self.spec.duplicate;
        if self.spec.reorder > 0.0 && self.rng.uniform(0.0, 1.0) < self.spec.reorder {
            return Fate::Send { at_us: now_us, twice };
        }
        let jitter = self.spec.jitter_us as f64 * self.rng.uniform(-1.0, 1.0);
        let delay = (self.spec.delay_us as f64 + jitter).max(0.0) as u64;
        self.last_us = self.last_us.max(now_us + delay);
        Fate::Send { at_us: self.last_us, twice }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fates(spec: &str, n: u64) -> Vec<Fate> {
        let mut imp = Impairment::new(spec.parse().expect("spec"), 7);
        (0..n).map(|k| imp.fate(k * 1000)).collect()
    }

    #[test]
    fn specs_parse_as_tc_netem_writes_them() {
        let s: Spec =
            "delay 20ms 4ms loss gemodel 1% 25% 70% 0.1% duplicate 1% reorder 5%".parse().expect("spec");
        assert_eq!((s.delay_us, s.jitter_us, s.duplicate, s.reorder), (20_000, 4_000, 0.01, 0.05));
        assert_eq!(
            s.loss,
            Some(PacketLoss::GilbertElliott { p: 0.01, r: 0.25, bad_loss: 0.7, good_loss: 0.001 })
        );
        assert_eq!("loss 10%".parse::<Spec>(), "loss random 10%".parse::<Spec>());
        let ge: Spec = "loss gemodel 2%".parse().expect("gemodel defaults");
        assert_eq!(
            ge.loss,
            Some(PacketLoss::GilbertElliott { p: 0.02, r: 0.98, bad_loss: 1.0, good_loss: 0.0 })
        );
        assert_eq!("".parse::<Spec>(), Ok(Spec::default()));
        assert_eq!("delay 1.5s".parse::<Spec>().map(|s| s.delay_us), Ok(1_500_000));
    }

    #[test]
    fn bad_specs_are_refused_with_the_word() {
        for bad in ["loss 120%", "loss x%", "rate 1000kbit", "delay", "delay 61s", "duplicate", "corrupt 1%"]
        {
            let e = bad.parse::<Spec>().expect_err(bad);
            assert!(!e.0.is_empty(), "{bad}");
        }
        assert!("rate 1kbit".parse::<Spec>().expect_err("rate").0.contains("rate"));
    }

    #[test]
    fn random_loss_loses_its_fraction() {
        let f = fates("loss 10%", 100_000);
        let lost = f.iter().filter(|f| **f == Fate::Drop).count() as f64 / f.len() as f64;
        assert!((lost - 0.10).abs() < 0.005, "{lost}");
        assert!(fates("loss 0%", 1000).iter().all(|f| matches!(f, Fate::Send { twice: false, .. })));
    }

    #[test]
    fn gilbert_elliott_loss_comes_in_bursts_of_mean_length_1_over_r() {
        // The sweeps' bursty 10 %: mean burst 5 packets.
        let (r, rate) = (0.2, 0.1);
        let p = rate * r / (1.0 - rate);
        let f = fates(&format!("loss gemodel {}% {}% 100% 0%", p * 100.0, r * 100.0), 200_000);
        let lost: Vec<bool> = f.iter().map(|f| *f == Fate::Drop).collect();
        let n_lost = lost.iter().filter(|l| **l).count() as f64;
        let bursts = lost.windows(2).filter(|w| !w[0] && w[1]).count() as f64;
        assert!((n_lost / lost.len() as f64 - rate).abs() < 0.01, "rate {}", n_lost / lost.len() as f64);
        assert!((n_lost / bursts - 1.0 / r).abs() < 0.4, "mean burst {}", n_lost / bursts);
    }

    #[test]
    fn delayed_packets_keep_their_order_and_reordered_ones_overtake() {
        let f = fates("delay 20ms 5ms", 1000);
        let at: Vec<u64> =
            f.iter().map(|f| if let Fate::Send { at_us, .. } = f { *at_us } else { 0 }).collect();
        assert!(at.windows(2).all(|w| w[0] <= w[1]), "in order");
        assert!(
            at.iter().enumerate().all(|(k, a)| *a >= k as u64 * 1000 + 15_000),
            "at least delay - jitter"
        );
        let mut imp = Impairment::new("delay 50ms reorder 50%".parse().expect("spec"), 3);
        let sent: Vec<u64> = (0..1000)
            .map(|k| match imp.fate(k * 1000) {
                Fate::Send { at_us, .. } => at_us,
                Fate::Drop => unreachable!("no loss"),
            })
            .collect();
        let overtaking = sent.windows(2).filter(|w| w[1] < w[0]).count();
        assert!(overtaking > 100, "{overtaking} packets overtook the one before");
        let at_once = sent.iter().enumerate().filter(|(k, a)| **a == *k as u64 * 1000).count();
        assert!((at_once as f64 / 1000.0 - 0.5).abs() < 0.06, "{at_once} sent at once");
    }

    #[test]
    fn duplicates_come_at_their_rate() {
        let twice = fates("duplicate 20%", 50_000)
            .iter()
            .filter(|f| matches!(f, Fate::Send { twice: true, .. }))
            .count();
        assert!((twice as f64 / 50_000.0 - 0.2).abs() < 0.01, "{twice}");
    }
}
