//! The block's attitude disturbance: its distinct sinusoids, evaluated once per step from one
//! sine per distinct frequency. Campaigns scale the paper's sinusoid per world, so a block has
//! eight sinusoids but two frequencies: `offset + sum a_i sin(w_i t)` folds the shared sines
//! in `plant::Sinusoid::at`'s order, the same bits.

use plant::Sinusoid;

#[derive(Debug, Clone, Default)]
pub(super) struct AttitudeSines {
    sinusoids: Vec<Sinusoid>,
    /// Per sinusoid, the index into `frequencies` of each term.
    terms: Vec<Vec<usize>>,
    frequencies: Vec<f64>,
    sines: Vec<f64>,
    /// Each sinusoid's value at the last [`AttitudeSines::at`].
    values: Vec<f64>,
}

impl AttitudeSines {
    /// The id of `s`'s value in [`AttitudeSines::values`], adding it if new.
    pub(super) fn add(&mut self, s: &Sinusoid) -> usize {
        if let Some(id) = self.sinusoids.iter().position(|x| x == s) {
            return id;
        }
        let ids = s
            .terms
            .iter()
            .map(|&(_, w)| {
                self.frequencies.iter().position(|f| f.to_bits() == w.to_bits()).unwrap_or_else(|| {
                    self.frequencies.push(w);
                    self.frequencies.len() - 1
                })
            })
            .collect();
        self.sinusoids.push(s.clone());
        self.terms.push(ids);
        self.values.push(0.0);
        self.sines.resize(self.frequencies.len(), 0.0);
        self.sinusoids.len() - 1
    }

    /// Every sinusoid at `t_s`.
    pub(super) fn at(&mut self, t_s: f64) {
        for (sine, w) in self.sines.iter_mut().zip(&self.frequencies) {
            *sine = (w * t_s).sin();
        }
        for ((value, s), ids) in self.values.iter_mut().zip(&self.sinusoids).zip(&self.terms) {
            *value = s.terms.iter().zip(ids).fold(s.offset, |acc, (&(a, _), &j)| acc + a * self.sines[j]);
        }
    }

    pub(super) fn values(&self) -> &[f64] {
        &self.values
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_frequencies_give_each_sinusoid_its_own_bits() {
        let paper = Sinusoid::paper_attitude();
        let scaled = Sinusoid {
            offset: 0.3 * paper.offset,
            terms: paper.terms.iter().map(|&(a, w)| (1.7 * a, w)).collect(),
        };
        let other = Sinusoid { offset: -0.2, terms: vec![(0.4, 3.0), (0.1, paper.terms[1].1)] };
        let mut sines = AttitudeSines::default();
        let ids = [sines.add(&paper), sines.add(&scaled), sines.add(&other), sines.add(&paper)];
        assert_eq!(ids, [0, 1, 2, 0]);
        assert_eq!(sines.frequencies.len(), 3, "two of the paper's, one more");
        for k in [0u64, 1, 999, 123_456, 159_999] {
            let t = k as f64 * 1e-3;
            sines.at(t);
            for (id, s) in [(0, &paper), (1, &scaled), (2, &other)] {
                assert_eq!(sines.values()[id].to_bits(), s.at(t).to_bits(), "sinusoid {id} at {t} s");
            }
        }
    }
}
