//! Flying a campaign's samples: one function turns runs into metrics ([`evaluate`], the one
//! place the scalar runner is called), and [`outcomes`] turns a range of samples into
//! [`SampleOutcome`]s, the unit that threads and workers hand back.

use super::config::{Campaign, CampaignError};
use crate::metrics::RunMetrics;
use crate::mission::RunSpec;
use crate::runner::{Frame, Observer};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicUsize, Ordering};

/// What a campaign keeps of one flight.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlightMetrics {
    /// Worst follower's RMS formation error after the transient [m]; NaN if not sampled.
    pub rmse_m: f64,
    /// Worst follower's peak formation error after the transient [m]; NaN if not sampled.
    pub peak_m: f64,
    /// Worst pulse recovery time over every vehicle and pulse [s]: NaN when the world has no
    /// pulse, infinite when some pulse response never settled.
    pub recovery_s: f64,
    /// Smallest distance between any two vehicles over the whole flight [m].
    pub min_separation_m: f64,
    /// Every state stayed finite.
    pub finite: bool,
}

impl FlightMetrics {
    pub fn from_run(m: &RunMetrics, min_separation_m: f64) -> Self {
        let followers = m.vehicles.iter().skip(1);
        let peak_m = followers.filter_map(|v| v.peak_after_m).reduce(f64::max).unwrap_or(f64::NAN);
        let recovery_s = match crate::study::worst_recovery(m) {
            None => f64::NAN,
            Some(None) => f64::INFINITY,
            Some(Some(s)) => s,
        };
        Self {
            rmse_m: m.formation_rmse_after_m.unwrap_or(f64::NAN),
            peak_m,
            recovery_s,
            min_separation_m,
            finite: m.finite,
        }
    }
}

/// One sample: its drawn values and one [`FlightMetrics`] per controller, in the campaign's
/// controller order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleOutcome {
    pub sample: u64,
    pub values: Vec<f64>,
    pub flights: Vec<FlightMetrics>,
}

/// The smallest distance between any two vehicles, every step.
struct MinSeparation(f64);

impl Observer for MinSeparation {
    fn observe(&mut self, frame: &Frame<'_>) {
        let o = frame.outcomes;
        for i in 0..o.len() {
            for j in i + 1..o.len() {
                self.0 = self.0.min((o[i].state.p - o[j].state.p).norm());
            }
        }
    }
}

/// Flies every run on `threads` threads; results in the order of `specs`, whatever the
/// thread count (each run is independent and deterministic).
pub fn evaluate(specs: &[RunSpec], threads: usize) -> Vec<FlightMetrics> {
    let next = AtomicUsize::new(0);
    let mut slots: Vec<Option<FlightMetrics>> = vec![None; specs.len()];
    let chunks = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads.clamp(1, specs.len().max(1)))
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(spec) = specs.get(i) else { break mine };
                        let mut sep = MinSeparation(f64::INFINITY);
                        let m = crate::runner::evaluate(spec, &mut [&mut sep]);
                        mine.push((i, FlightMetrics::from_run(&m, sep.0)));
                    }
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join()).collect::<Vec<_>>()
    });
    for chunk in chunks {
        // A panicked worker leaves its slots empty; they become a non-finite flight below.
        for (i, m) in chunk.into_iter().flatten() {
            slots[i] = Some(m);
        }
    }
    slots
        .into_iter()
        .map(|m| {
            m.unwrap_or(FlightMetrics {
                rmse_m: f64::NAN,
                peak_m: f64::NAN,
                recovery_s: f64::NAN,
                min_separation_m: f64::NAN,
                finite: false,
            })
        })
        .collect()
}

/// Samples `first .. first + count` of `campaign`, flown on `threads` threads.
pub fn outcomes(
    campaign: &Campaign,
    first: u64,
    count: u64,
    threads: usize,
) -> Result<Vec<SampleOutcome>, CampaignError> {
    let n = campaign.controllers.len();
    let mut specs = Vec::with_capacity(count as usize * n);
    let mut values = Vec::with_capacity(count as usize);
    for s in first..first + count {
        values.push(campaign.values(s));
        specs.extend(campaign.sample(s)?);
    }
    let flights = evaluate(&specs, threads);
    Ok(values
        .into_iter()
        .zip(flights.chunks(n))
        .zip(first..)
        .map(|((values, f), sample)| SampleOutcome { sample, values, flights: f.to_vec() })
        .collect())
}
