//! The batched core against the scalar one: every outcome of every step, and every metric.

use super::*;
use crate::metrics::RunMetrics;
use crate::mission::ControllerKind;
use crate::scenario::{Circumstance, Scenario, CIRCUMSTANCES, SCENARIOS};

/// A small counter-based generator (SplitMix64), so the worlds are the same in every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// `n` random worlds of `controller` (or a random one per world): every scenario and
/// circumstance, 1-3 followers, delays, exchange periods, wind, gusts, off-nominal models.
fn worlds(seed: u64, n: usize, controller: Option<ControllerKind>, duration_s: f64) -> Vec<RunSpec> {
    let mut rng = Rng(seed);
    (0..n)
        .map(|_| {
            let scenario = Scenario::named(SCENARIOS[rng.below(SCENARIOS.len())]).expect("known");
            let circumstance: Circumstance =
                CIRCUMSTANCES[rng.below(CIRCUMSTANCES.len())].parse().expect("known");
            let kind = controller.unwrap_or(ControllerKind::ALL[rng.below(4)]);
            let mut s = RunSpec::new(scenario, circumstance, kind, 1 + rng.below(3)).expect("valid");
            s.duration_s = duration_s;
            s.delay_steps = [0, 1, rng.below(40) as u64][rng.below(3)];
            s.exchange_every_steps = [1, 1 + rng.below(20) as u64][rng.below(2)];
            if rng.below(3) == 0 {
                s.wind = Some(plant::Wind::Constant {
                    force_n: [rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2)],
                });
            }
            if rng.below(3) == 0 {
                s.gusts = Some(plant::Gusts {
                    amplitude_n: [rng.uniform(0.0, 0.6), rng.uniform(0.0, 0.6), rng.uniform(0.0, 0.2)],
                    period_s: rng.uniform(0.1, 2.0),
                    seed: rng.next(),
                });
            }
            s
        })
        .collect()
}

/// Every float of an outcome as bits, so that -0.0, NaN and every ulp count.
fn bits(o: &StepOutcome) -> Vec<u64> {
    let mut v: Vec<f64> = o.state.to_array().to_vec();
    let t = &o.target;
    v.extend(t.p.iter().chain(&t.v).chain(&t.a).copied());
    v.push(t.psi_rad);
    let c = &o.output;
    v.push(c.command.thrust_n);
    for x in [c.command.torque_nm, c.specific_thrust, c.zeta_d, c.p_err, c.v_err, c.zeta_err] {
        v.extend(x.iter().copied());
    }
    let r = &o.record;
    v.push(r.applied.thrust_n);
    v.extend(r.applied.torque_nm.iter().copied());
    v.push(r.applied.omega_r_rad_s);
    v.extend(r.applied.rotor_rad_s);
    let d = &r.derivative;
    for x in [d.p, d.v, d.zeta, d.eta, o.disturbance.force_n, o.disturbance.torque_nm] {
        v.extend(x.iter().copied());
    }
    let mut out: Vec<u64> = v.iter().map(|x| x.to_bits()).collect();
    out.push(u64::from(o.fault));
    out
}

/// The scalar fleets of `spec`, every twin flown from the start (the pulse-free one too, as
/// `sim::runner::run` flew it before it was forked at the first pulse).
fn scalar_fleets(spec: &RunSpec) -> Vec<crate::runner::Fleet> {
    let mut out = vec![crate::runner::Fleet::new(spec.agents(true), spec)];
    if spec.flies_twin() {
        out.push(crate::runner::Fleet::new(spec.agents(false), spec));
    }
    if !spec.pulses().is_empty() {
        let mut agents = spec.agents(true);
        for a in &mut agents {
            a.disturbance.pulses.clear();
        }
        out.push(crate::runner::Fleet::new(agents, spec));
    }
    out
}

/// The instruction sets this CPU runs: each must give the scalar step's bits.
fn isas() -> Vec<Isa> {
    Isa::ALL.into_iter().filter(|isa| isa.supported()).collect()
}

#[test]
fn every_outcome_of_random_worlds_equals_the_scalar_step_bit_for_bit() {
    for isa in isas() {
        let compared = every_outcome_equals_the_scalar_step(&worlds(1, 40, None, 4.0), isa);
        assert!(compared > 500_000, "{compared} outcomes compared");
    }
}

#[test]
fn links_too_long_for_the_ring_fly_as_leader_links_with_the_same_bits() {
    // A delay of 1.1 s at 1 kHz needs more steps than `ring` keeps: every lane's link flies.
    let mut specs = worlds(7, 16, None, 2.5);
    for s in &mut specs {
        s.delay_steps += 1_100;
    }
    for isa in isas() {
        let compared = every_outcome_equals_the_scalar_step(&specs, isa);
        assert!(compared > 100_000, "{compared} outcomes compared");
    }
}

#[test]
fn blocks_of_ideal_links_equal_the_scalar_step_bit_for_bit() {
    // Every lane of a block with no delay and no exchange period: the followers' targets come
    // from this step's leader in one lane loop, without the link.
    let mut specs = worlds(6, 24, None, 2.0);
    for s in &mut specs {
        s.delay_steps = 0;
        s.exchange_every_steps = 1;
    }
    for isa in isas() {
        let compared = every_outcome_equals_the_scalar_step(&specs, isa);
        assert!(compared > 100_000, "{compared} outcomes compared");
    }
}

#[test]
fn the_lanes_cascade_equals_the_scalar_one_bit_for_bit() {
    let mut rng = Rng(7);
    let mut draw = |lo: f64, hi: f64| rng.uniform(lo, hi);
    for n in 0..20_000 {
        let mut lane =
            |_| (draw(-40.0, 40.0), draw(-40.0, 40.0), draw(-20.0, 60.0), draw(0.2, 1.0), draw(-4.0, 4.0));
        let draws: [(f64, f64, f64, f64, f64); LANES] = core::array::from_fn(&mut lane);
        let mut a: L3 =
            core::array::from_fn(|ax| core::array::from_fn(|i| [draws[i].0, draws[i].1, draws[i].2][ax]));
        // Some lanes not a number, some past the tilt limit (the large draws), some in hover.
        if n % 7 == 0 {
            a[n % 3][n % LANES] = f64::NAN;
        }
        if n % 5 == 0 {
            a = [[0.0; LANES], [0.0; LANES], [9.81; LANES]];
        }
        let mass: lanes::L = core::array::from_fn(|i| 0.5 + 0.1 * i as f64);
        let gravity = [9.81; LANES];
        let cos_tilt: lanes::L = core::array::from_fn(|i| draws[i].3);
        let (sin_psi, cos_psi): (lanes::L, lanes::L) =
            (core::array::from_fn(|i| draws[i].4.sin()), core::array::from_fn(|i| draws[i].4.cos()));
        let got = lanes::thrust_and_tilt_lanes(&a, &mass, &gravity, &cos_tilt, &sin_psi, &cos_psi);
        for i in 0..LANES {
            let demand = Vector3::new(a[0][i], a[1][i], a[2][i]);
            let want = control::cascade::thrust_and_tilt(
                &demand,
                mass[i],
                gravity[i],
                cos_tilt[i],
                sin_psi[i],
                cos_psi[i],
            );
            let want = [want.thrust_n, want.phi_d_rad, want.theta_d_rad];
            for (g, w) in got.iter().zip(want) {
                assert_eq!(g[i].to_bits(), w.to_bits(), "draw {n} lane {i}: {a:?}");
            }
        }
    }
}

/// How many outcomes were compared.
fn every_outcome_equals_the_scalar_step(specs: &[RunSpec], isa: Isa) -> u64 {
    let blocks = plan(specs);
    assert!(blocks.iter().any(|b| b.len() > 1), "some blocks step several worlds at once");
    let mut compared = 0u64;
    for members in &blocks {
        let members_specs: Vec<&RunSpec> = members.iter().map(|&i| &specs[i]).collect();
        let mut block = Block::new(&members_specs).expect("fresh agents of one shape");
        block.isa = isa;
        // Every fleet's every step is compared, the pulse-free twin's after its pulses too.
        block.keep_twins = true;
        let mut scalar: Vec<Vec<crate::runner::Fleet>> =
            members_specs.iter().map(|s| scalar_fleets(s)).collect();
        for k in 0..block.steps {
            block.step(k);
            for (i, spec) in members_specs.iter().enumerate() {
                for (f, fleet) in scalar[i].iter_mut().enumerate() {
                    fleet.step(k, k as f64 * spec.dt_s, spec);
                    for (v, want) in fleet.outcomes.iter().enumerate() {
                        let got = block.outcome(f, v, i);
                        assert!(
                            bits(&got) == bits(want),
                            "{isa:?}: world {} fleet {f} vehicle {v} step {k}:\n{got:?}\n{want:?}",
                            members[i]
                        );
                        compared += 1;
                    }
                }
            }
        }
    }
    compared
}

fn json(m: &RunMetrics) -> String {
    serde_json::to_string(m).expect("metrics serialise")
}

#[test]
fn metrics_equal_the_scalar_runner_on_any_thread_count() {
    let mut specs = worlds(2, 24, Some(ControllerKind::Hinf), 12.5);
    specs.extend(worlds(3, 20, Some(ControllerKind::HinfI), 12.5));
    specs.extend(worlds(4, 5, None, 31.0));
    let want: Vec<String> = specs.iter().map(|s| json(&crate::runner::evaluate(s, &mut []))).collect();
    for (threads, isa) in [1, 3].into_iter().flat_map(|t| isas().into_iter().map(move |isa| (t, isa))) {
        let got: Vec<String> = run_with(&specs, threads, isa).iter().map(json).collect();
        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(g, w, "world {i} on {threads} threads, {isa:?}");
        }
    }
}

#[test]
fn worlds_of_different_shapes_go_to_different_blocks_with_the_same_results() {
    let base = worlds(5, 1, Some(ControllerKind::Ibs), 1.0).remove(0);
    let mut longer = base.clone();
    longer.duration_s = 2.0;
    let mut delayed = base.clone();
    delayed.delay_steps += 3;
    assert!(Block::new(&[&base, &longer]).is_none(), "different step counts are different shapes");
    let mixed = vec![base, longer, delayed];
    assert_eq!(plan(&mixed), vec![vec![0, 2], vec![1]], "a delay is per lane, a duration is not");
    let got: Vec<String> = run(&mixed, 2).iter().map(json).collect();
    let want: Vec<String> = mixed.iter().map(|s| json(&crate::runner::evaluate(s, &mut []))).collect();
    assert_eq!(got, want);
}

/// Disturbed worlds long enough for their pulses to begin (path1's at 10 s, path2's at 20 s),
/// half of them without the undisturbed twin (`l2_gain` off, as campaigns fly).
fn pulsed_worlds(seed: u64, n: usize) -> Vec<RunSpec> {
    let mut specs = worlds(seed, n, None, 21.0);
    for (i, s) in specs.iter_mut().enumerate() {
        s.circumstance = Circumstance::Disturbed;
        s.l2_gain = i % 2 == 0;
    }
    specs
}

#[test]
fn the_forked_pulse_free_twin_equals_the_scalar_one_flown_from_the_start_bit_for_bit() {
    // The block forks its pulse-free twin at its first pulse onset; the scalar fleets here fly
    // it from step 0, so every outcome before and after the fork is compared with the old way.
    let specs = pulsed_worlds(9, 12);
    assert!(specs.iter().all(|s| s.pulse_fork_step() < s.steps()));
    for isa in isas() {
        let compared = every_outcome_equals_the_scalar_step(&specs, isa);
        assert!(compared > 1_000_000, "{compared} outcomes compared");
    }
}

#[test]
fn metrics_without_the_undisturbed_twin_equal_the_scalar_runner() {
    let specs = pulsed_worlds(10, 10);
    let want: Vec<String> = specs.iter().map(|s| json(&crate::runner::evaluate(s, &mut []))).collect();
    let got: Vec<String> = run(&specs, 2).iter().map(json).collect();
    assert_eq!(got, want);
    let l2 = |s: &str| s.contains("\"l2_gain\":null");
    assert!(specs.iter().zip(&got).all(|(s, g)| l2(g) != s.l2_gain), "no L2 gain without its twin");
}

#[test]
fn the_pulse_free_twin_stops_once_every_pulse_has_recovered_and_the_metrics_stay_the_same() {
    // Pulses at 4, 6 and 9 s that recover well before the end: the block stops the twin
    // then, and no metric tells.
    let mut specs = worlds(11, 8, Some(ControllerKind::Hinf), 30.0);
    for s in &mut specs {
        s.circumstance = Circumstance::Disturbed;
        s.scenario.pulse_times_s = [4.0, 6.0, 9.0];
        s.l2_gain = false;
    }
    let want: Vec<String> = specs.iter().map(|s| json(&crate::runner::evaluate(s, &mut []))).collect();
    for members in plan(&specs) {
        let worlds: Vec<&RunSpec> = members.iter().map(|&i| &specs[i]).collect();
        let mut block = Block::new(&worlds).expect("fresh agents of one shape");
        let mut retired_at = None;
        for k in 0..block.steps {
            block.step(k);
            if block.retired && retired_at.is_none() {
                retired_at = Some(k);
            }
        }
        let k = retired_at.expect("every pulse recovers before the end");
        assert!(k + 5_000 < block.steps, "the twin stopped at step {k} of {}", block.steps);
        for (i, m) in members.iter().zip(block.finish()) {
            assert_eq!(json(&m), want[*i], "world {i}");
        }
    }
}
