//! One simulated agent (vehicle + controller + disturbances) and the leader link that hands the
//! leader's samples to followers with a delay and a sample-and-hold exchange period.
//!
//! The distributed agent of the runtime steps exactly this type, so a lockstep run and the
//! offline runner perform the same floating-point operations in the same order.

use control::{follower_target, ControlOutput, Controller, Geometry, LeaderSample, Target};
use nalgebra::Vector3;
use plant::{Command, Disturbance, DisturbanceModel, State, StepRecord, Vehicle};
use std::collections::VecDeque;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Role {
    Leader,
    Follower(Geometry),
}

/// Everything one control step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// State at `t_k`, the one the controller saw.
    pub state: State,
    pub target: Target,
    pub output: ControlOutput,
    pub record: StepRecord,
    pub disturbance: Disturbance,
    /// The controller's command was not finite and hover thrust flew instead
    /// ([`Agent::step`]).
    pub fault: bool,
}

impl StepOutcome {
    /// What this vehicle publishes when it leads: state at `t_k` with its true acceleration
    /// and yaw derivatives at `t_k`.
    pub fn leader_sample(&self) -> LeaderSample {
        LeaderSample {
            p: self.state.p,
            v: self.state.v,
            a: self.record.derivative.v,
            psi_rad: self.state.zeta[2],
            psi_rate_rad_s: self.state.eta[2],
            psi_acc_rad_s2: self.record.derivative.eta[2],
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    pub vehicle: Vehicle,
    pub controller: Controller,
    pub disturbance: DisturbanceModel,
    pub role: Role,
}

impl Agent {
    /// One step at index `k`: sample the disturbance, run the controller on the state at
    /// `t_k` against `target`, and integrate over `dt_s`.
    ///
    /// A command that is not finite (a controller fed garbage) would reach the mixer, which
    /// clips NaN to zero rotor speed: the vehicle would drop. It flies the nominal hover thrust
    /// with zero torque instead, and the outcome says so (`fault`). Finite commands are used
    /// as they are, so this costs a finite flight nothing.
    #[inline]
    pub fn step(&mut self, k: u64, target: &Target, dt_s: f64) -> StepOutcome {
        let state = self.vehicle.state;
        let disturbance = self.disturbance.sample(k, dt_s);
        let trig = plant::EulerTrig::of(&state.zeta);
        let mut output = self.controller.update_with(&state, &trig, target, self.vehicle.last.omega_r_rad_s);
        let fault =
            !(output.command.thrust_n.is_finite() && output.command.torque_nm.iter().all(|t| t.is_finite()));
        if fault {
            output.command = self.hover_command();
        }
        let record = self.vehicle.step_with(k, &trig, &output.command, &disturbance, dt_s);
        StepOutcome { state, target: *target, output, record, disturbance, fault }
    }

    /// One step at index `k` with the rotors idle (landed, or cut by an e-stop): the plant
    /// integrates gravity and the disturbance and rests on the ground. The controller is not
    /// run; `target` is what the outcome records.
    pub fn step_idle(&mut self, k: u64, target: &Target, dt_s: f64) -> StepOutcome {
        let state = self.vehicle.state;
        let disturbance = self.disturbance.sample(k, dt_s);
        let trig = plant::EulerTrig::of(&state.zeta);
        let command = Command { thrust_n: 0.0, torque_nm: Vector3::zeros() };
        let record = self.vehicle.step_with(k, &trig, &command, &disturbance, dt_s);
        let output = ControlOutput {
            command,
            specific_thrust: Vector3::zeros(),
            zeta_d: Vector3::zeros(),
            p_err: target.p - state.p,
            v_err: target.v - state.v,
            zeta_err: Vector3::zeros(),
        };
        StepOutcome { state, target: *target, output, record, disturbance, fault: false }
    }

    /// Hover thrust of the controller's nominal model, no torque.
    pub fn hover_command(&self) -> Command {
        let m = &self.controller.model;
        Command { thrust_n: m.mass_kg * m.gravity_mps2, torque_nm: Vector3::zeros() }
    }

    /// The follower's target from the leader sample it holds, or a hover where it stands
    /// before any sample has arrived.
    pub fn follower_target(geometry: &Geometry, leader: Option<&LeaderSample>, hold: &Target) -> Target {
        leader.map_or(*hold, |l| follower_target(geometry, l))
    }
}

/// Delivers leader samples: the follower at step `k` holds the newest sample of a step
/// `j <= k - delay` with `j` a multiple of `exchange_every` (the leader publishes every
/// `exchange_every` steps; the network takes `delay` steps).
///
/// With [`LinkFaults`] (issue 12's sweeps) each published sample is lost with the faults'
/// loss model, and its delay varies by up to `jitter_frac` around `delay`; a sample that
/// arrives after a newer one is ignored, as the runtime's leader slot keeps the newest step.
/// Without faults no random number is drawn and the link is exactly the one above.
#[derive(Debug, Clone)]
pub struct LeaderLink {
    delay_steps: u64,
    exchange_every: u64,
    /// (arrival step, publishing step, sample), in publishing order.
    in_flight: VecDeque<(u64, u64, LeaderSample)>,
    held: Option<(u64, LeaderSample)>,
    faults: Option<FaultState>,
}

impl LeaderLink {
    pub fn new(delay_steps: u64, exchange_every: u64) -> Self {
        Self {
            delay_steps,
            exchange_every: exchange_every.max(1),
            in_flight: VecDeque::new(),
            held: None,
            faults: None,
        }
    }

    /// This link with `faults`, drawn from the stream `stream` of the faults' seed (one stream
    /// per follower, so followers lose different samples).
    #[must_use]
    pub fn with_faults(mut self, faults: &LinkFaults, stream: u64) -> Self {
        self.faults = (!faults.is_none()).then(|| FaultState::new(faults, stream));
        self
    }

    /// The leader's sample of step `j`; dropped unless `j` is a publishing step.
    pub fn publish(&mut self, j: u64, sample: LeaderSample) {
        if !j.is_multiple_of(self.exchange_every) {
            return;
        }
        let delay = match &mut self.faults {
            None => self.delay_steps,
            Some(f) => match f.next(self.delay_steps) {
                Some(delay) => delay,
                None => return,
            },
        };
        self.in_flight.push_back((j + delay, j, sample));
    }

    /// The sample the follower holds at step `k`.
    pub fn at(&mut self, k: u64) -> Option<&LeaderSample> {
        if self.faults.is_none() {
            // Constant delay: arrivals are in publishing order.
            while let Some(&(arrival, j, s)) = self.in_flight.front() {
                if arrival > k {
                    break;
                }
                self.held = Some((j, s));
                self.in_flight.pop_front();
            }
        } else {
            let held = &mut self.held;
            self.in_flight.retain(|&(arrival, j, s)| {
                if arrival > k {
                    return true;
                }
                if held.is_none_or(|(h, _)| j > h) {
                    *held = Some((j, s));
                }
                false
            });
        }
        self.held.as_ref().map(|(_, s)| s)
    }
}

/// How a leader link loses samples.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Loss {
    #[default]
    None,
    /// Each sample independently, with probability `p`.
    Random { p: f64 },
    /// The Gilbert model (Gilbert-Elliott with no loss in the good state and every sample lost
    /// in the bad one), as netem's `loss gemodel P R 100 0`: good to bad with probability
    /// `p_enter`, bad to good with `p_leave` per sample; mean loss `p_enter / (p_enter +
    /// p_leave)`, mean burst `1 / p_leave` samples.
    Bursty { p_enter: f64, p_leave: f64 },
}

impl Loss {
    /// Bursts of `mean_burst` samples on average (>= 1) with a mean loss rate `rate` in [0, 1).
    pub fn bursty(rate: f64, mean_burst: f64) -> Self {
        let p_leave = 1.0 / mean_burst.max(1.0);
        Loss::Bursty { p_enter: rate * p_leave / (1.0 - rate).max(f64::EPSILON), p_leave }
    }

    /// The long-run fraction of samples lost.
    pub fn mean_rate(&self) -> f64 {
        match *self {
            Loss::None => 0.0,
            Loss::Random { p } => p,
            Loss::Bursty { p_enter, p_leave } => p_enter / (p_enter + p_leave),
        }
    }
}

/// Communication faults of every leader link of a run (none by default).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LinkFaults {
    /// Each sample's delay is `delay * (1 + jitter_frac * u)`, `u` uniform in [-1, 1], rounded
    /// to whole steps (netem's `delay D J` with a uniform distribution).
    pub jitter_frac: f64,
    pub loss: Loss,
    /// Seed of every random draw: a run with faults is reproducible from it.
    pub seed: u64,
}

impl LinkFaults {
    pub fn is_none(&self) -> bool {
        self.jitter_frac == 0.0 && self.loss == Loss::None
    }
}

#[derive(Debug, Clone)]
struct FaultState {
    faults: LinkFaults,
    rng: SplitMix64,
    bad: bool,
}

impl FaultState {
    fn new(faults: &LinkFaults, stream: u64) -> Self {
        let seed = faults.seed ^ stream.wrapping_mul(0xD6E8_FEB8_6659_FD93);
        Self { faults: *faults, rng: SplitMix64(seed), bad: false }
    }

    /// The delay of the next sample, or `None` when it is lost.
    fn next(&mut self, delay_steps: u64) -> Option<u64> {
        let lost = match self.faults.loss {
            Loss::None => false,
            Loss::Random { p } => self.rng.unit() < p,
            Loss::Bursty { p_enter, p_leave } => {
                let flip = self.rng.unit() < if self.bad { p_leave } else { p_enter };
                self.bad ^= flip;
                self.bad
            }
        };
        let u = 2.0 * self.rng.unit() - 1.0;
        let delay = (delay_steps as f64 * (1.0 + self.faults.jitter_frac * u)).round().max(0.0) as u64;
        (!lost).then_some(delay)
    }
}

/// splitmix64 (Steele, Lea, Flood 2014): a tiny, well-mixed generator, enough for fault draws,
/// and the same on every platform.
#[derive(Debug, Clone)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn sample(x: f64) -> LeaderSample {
        LeaderSample { p: Vector3::new(x, 0.0, 0.0), ..LeaderSample::default() }
    }

    fn leader() -> Agent {
        let scenario = crate::Scenario::named("path1").expect("path1");
        let spec =
            crate::RunSpec::new(scenario, crate::Circumstance::Nominal, crate::ControllerKind::Hinf, 1)
                .expect("spec");
        spec.agents(false).swap_remove(0)
    }

    #[test]
    fn a_non_finite_command_flies_hover_thrust_never_zero_rotors() {
        let mut agent = leader();
        let bad = Target::hold(Vector3::new(f64::NAN, 0.0, 1.0), 0.0);
        let out = agent.step(0, &bad, 1e-3);
        assert!(out.fault);
        assert_eq!(out.output.command, agent.hover_command());
        assert!(out.record.applied.rotor_rad_s.iter().all(|w| *w > 0.0), "{:?}", out.record.applied);
        let fine = agent.step(1, &Target::hold(Vector3::new(0.0, 0.0, 1.0), 0.0), 1e-3);
        assert!(!fine.fault);
    }

    #[test]
    fn idle_rotors_let_the_vehicle_fall_and_rest_on_the_ground() {
        let mut agent = leader();
        agent.vehicle.state.p = Vector3::new(1.0, 0.0, 0.3);
        let here = Target::hold(agent.vehicle.state.p, 0.0);
        for k in 0..1000 {
            let out = agent.step_idle(k, &here, 1e-3);
            assert_eq!(out.record.applied.thrust_n, 0.0);
        }
        assert_eq!(agent.vehicle.state.p, Vector3::new(1.0, 0.0, 0.0));
    }

    #[test]
    fn zero_delay_sees_the_same_step() {
        let mut link = LeaderLink::new(0, 1);
        link.publish(0, sample(0.0));
        assert_eq!(link.at(0).map(|s| s.p[0]), Some(0.0));
    }

    #[test]
    fn delay_and_exchange_period_compose() {
        let mut link = LeaderLink::new(1, 10);
        let mut seen = Vec::new();
        for k in 0..25u64 {
            seen.push(link.at(k).map(|s| s.p[0] as u64));
            link.publish(k, sample(k as f64));
        }
        assert_eq!(seen[0], None);
        assert_eq!(seen[1], Some(0));
        assert_eq!(seen[10], Some(0));
        assert_eq!(seen[11], Some(10));
        assert_eq!(seen[21], Some(20));
    }

    fn delivered(link: &mut LeaderLink, steps: u64) -> Vec<Option<u64>> {
        (0..steps)
            .map(|k| {
                link.publish(k, sample(k as f64));
                link.at(k).map(|s| s.p[0] as u64)
            })
            .collect()
    }

    #[test]
    fn faults_of_nothing_leave_the_link_as_it_is() {
        let plain = delivered(&mut LeaderLink::new(7, 10), 500);
        let faults = LinkFaults { seed: 99, ..LinkFaults::default() };
        assert!(faults.is_none());
        assert_eq!(delivered(&mut LeaderLink::new(7, 10).with_faults(&faults, 1), 500), plain);
    }

    #[test]
    fn random_loss_loses_about_its_rate_and_is_reproducible_from_the_seed() {
        let faults = LinkFaults { loss: Loss::Random { p: 0.3 }, seed: 5, ..LinkFaults::default() };
        let run =
            |seed_stream| delivered(&mut LeaderLink::new(0, 1).with_faults(&faults, seed_stream), 20_000);
        let a = run(0);
        assert_eq!(a, run(0), "same seed, same losses");
        assert_ne!(a, run(1), "another stream, other losses");
        // A step holds its own sample unless that sample was lost.
        let lost = a.iter().enumerate().filter(|(k, s)| **s != Some(*k as u64)).count();
        let rate = lost as f64 / a.len() as f64;
        assert!((rate - 0.3).abs() < 0.02, "lost {rate}");
    }

    #[test]
    fn bursty_loss_has_its_mean_rate_in_longer_runs_of_losses() {
        let loss = Loss::bursty(0.1, 5.0);
        approx::assert_relative_eq!(loss.mean_rate(), 0.1, epsilon = 1e-12);
        let faults = LinkFaults { loss, seed: 11, ..LinkFaults::default() };
        let seen = delivered(&mut LeaderLink::new(0, 1).with_faults(&faults, 0), 100_000);
        let lost: Vec<bool> = seen.iter().enumerate().map(|(k, s)| *s != Some(k as u64)).collect();
        let rate = lost.iter().filter(|l| **l).count() as f64 / lost.len() as f64;
        assert!((rate - 0.1).abs() < 0.015, "lost {rate}");
        let bursts = lost.windows(2).filter(|w| !w[0] && w[1]).count();
        let mean_burst = lost.iter().filter(|l| **l).count() as f64 / bursts as f64;
        assert!((mean_burst - 5.0).abs() < 0.5, "mean burst {mean_burst}");
    }

    #[test]
    fn jitter_varies_the_delay_within_its_band_and_never_goes_back_in_time() {
        let faults = LinkFaults { jitter_frac: 0.2, seed: 3, ..LinkFaults::default() };
        let mut link = LeaderLink::new(100, 10).with_faults(&faults, 0);
        let seen = delivered(&mut link, 5000);
        let mut ages = Vec::new();
        let mut newest = 0;
        for (k, s) in seen.iter().enumerate().skip(200) {
            let j = s.expect("held after the first delay");
            assert!(j >= newest, "step {k} went back from {newest} to {j}");
            newest = j;
            ages.push(k as u64 - j);
        }
        let (lo, hi) = (ages.iter().min().copied(), ages.iter().max().copied());
        // 80..120 steps of delay, plus up to 9 steps of sample-and-hold.
        assert!(lo >= Some(80) && hi <= Some(129), "ages {lo:?}..{hi:?}");
        assert!(hi > Some(110) && lo < Some(90), "the band is used: {lo:?}..{hi:?}");
    }
}
