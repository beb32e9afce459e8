//! Flying a campaign's samples: [`evaluate`] turns runs into metrics on the batched core
//! (`sim::batch`, eight worlds a block), [`evaluate_scalar`] is the same on the scalar runner
//! (the reference: equal to the bit, tested), and [`outcomes`] turns a range of samples into
//! [`SampleOutcome`]s, the unit that threads and workers hand back.
//!
//! The minimum separation is taken every [`SEPARATION_EVERY`] steps (10 ms at 1 kHz, in which
//! two vehicles close by at most a few centimetres), on both paths alike.

use super::config::{Campaign, CampaignError};
use crate::batch::{Block, LANES};
use crate::metrics::RunMetrics;
use crate::mission::{ControllerKind, RunSpec};
use crate::runner::{Frame, Observer};
use nalgebra::Vector3;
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

/// Worlds whose first pulse onsets fall in one window of this length are ordered by their
/// last onset (`evaluate`). 20 s gave the shortest twin flights of the windows tried on
/// `campaign.toml`'s onsets, 256 samples at a time (5-30 s).
const ONSET_WINDOW_S: f64 = 20.0;

/// Steps between two looks at the minimum separation.
pub const SEPARATION_EVERY: u64 = 10;

/// The smallest distance between any two of `positions`.
fn closest(positions: &[Vector3<f64>]) -> f64 {
    let mut d = f64::INFINITY;
    for i in 0..positions.len() {
        for j in i + 1..positions.len() {
            d = d.min((positions[i] - positions[j]).norm());
        }
    }
    d
}

/// The smallest distance between any two vehicles, every [`SEPARATION_EVERY`] steps.
struct MinSeparation(f64);

impl Observer for MinSeparation {
    fn observe(&mut self, frame: &Frame<'_>) {
        if frame.k.is_multiple_of(SEPARATION_EVERY) {
            let p: Vec<Vector3<f64>> = frame.outcomes.iter().map(|o| o.state.p).collect();
            self.0 = self.0.min(closest(&p));
        }
    }
}

/// One block of the batched core: up to [`LANES`] runs of one shape.
fn fly_block(worlds: &[&RunSpec]) -> Option<Vec<FlightMetrics>> {
    let mut block = Block::new(worlds)?;
    let vehicles = worlds[0].followers() + 1;
    let mut sep = vec![f64::INFINITY; worlds.len()];
    let mut p = Vec::with_capacity(vehicles);
    for k in 0..worlds[0].steps() {
        block.step(k);
        if k.is_multiple_of(SEPARATION_EVERY) {
            for (i, s) in sep.iter_mut().enumerate() {
                p.clear();
                p.extend((0..vehicles).map(|v| block.position(v, i)));
                *s = s.min(closest(&p));
            }
        }
    }
    Some(block.finish().iter().zip(sep).map(|(m, s)| FlightMetrics::from_run(m, s)).collect())
}

/// Flies every run on the batched core on `threads` threads; results in the order of `specs`,
/// whatever the thread count. Runs of one controller line (same laws, steps and twins) share
/// blocks, in the order of their first pulse onset; a block the batch cannot take flies on the
/// scalar runner.
pub fn evaluate(specs: &[RunSpec], threads: usize) -> Vec<FlightMetrics> {
    let mut groups: Vec<(Vec<ControllerKind>, bool, Vec<usize>)> = Vec::new();
    for (i, s) in specs.iter().enumerate() {
        let key = (s.controllers.clone(), s.pulses().is_empty());
        match groups.iter_mut().find(|g| g.0 == key.0 && g.1 == key.1) {
            Some(g) => g.2.push(i),
            None => groups.push((key.0, key.1, vec![i])),
        }
    }
    // A block flies its pulse-free twin from its earliest pulse onset until its last pulse has
    // recovered: worlds whose first onsets fall in the same window, and then whose last
    // onsets are close, share blocks, so that each flies its twin about as long as it needs
    // it. A world's result does not depend on its block.
    for g in &mut groups {
        g.2.sort_by_cached_key(|&i| {
            let s = &specs[i];
            let window = (ONSET_WINDOW_S / s.dt_s).max(1.0) as u64;
            (s.pulse_fork_step() / window, s.last_pulse_step())
        });
    }
    let blocks: Vec<Vec<usize>> =
        groups.iter().flat_map(|g| g.2.chunks(LANES).map(<[usize]>::to_vec)).collect();
    let next = AtomicUsize::new(0);
    let parts: Vec<Vec<(usize, FlightMetrics)>> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads.clamp(1, blocks.len().max(1)))
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    while let Some(members) = blocks.get(next.fetch_add(1, Ordering::Relaxed)) {
                        let worlds: Vec<&RunSpec> = members.iter().map(|&i| &specs[i]).collect();
                        let flown =
                            fly_block(&worlds).unwrap_or_else(|| evaluate_scalar(&specs_of(&worlds), 1));
                        mine.extend(members.iter().copied().zip(flown));
                    }
                    mine
                })
            })
            .collect();
        workers.into_iter().filter_map(|w| w.join().ok()).collect()
    });
    let mut slots: Vec<Option<FlightMetrics>> = vec![None; specs.len()];
    for (i, m) in parts.into_iter().flatten() {
        slots[i] = Some(m);
    }
    slots
        .into_iter()
        .zip(specs)
        .map(|(m, s)| m.unwrap_or_else(|| evaluate_scalar(std::slice::from_ref(s), 1)[0]))
        .collect()
}

fn specs_of(worlds: &[&RunSpec]) -> Vec<RunSpec> {
    worlds.iter().map(|w| (*w).clone()).collect()
}

/// [`evaluate`] on the scalar runner, run by run: the reference the batched path equals.
pub fn evaluate_scalar(specs: &[RunSpec], threads: usize) -> Vec<FlightMetrics> {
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
