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
#[derive(Debug, Clone)]
pub struct LeaderLink {
    delay_steps: u64,
    exchange_every: u64,
    in_flight: VecDeque<(u64, LeaderSample)>,
    held: Option<LeaderSample>,
}

impl LeaderLink {
    pub fn new(delay_steps: u64, exchange_every: u64) -> Self {
        Self { delay_steps, exchange_every: exchange_every.max(1), in_flight: VecDeque::new(), held: None }
    }

    /// The leader's sample of step `j`; dropped unless `j` is a publishing step.
    pub fn publish(&mut self, j: u64, sample: LeaderSample) {
        if j.is_multiple_of(self.exchange_every) {
            self.in_flight.push_back((j, sample));
        }
    }

    /// The sample the follower holds at step `k`.
    pub fn at(&mut self, k: u64) -> Option<&LeaderSample> {
        while let Some(&(j, s)) = self.in_flight.front() {
            if j + self.delay_steps > k {
                break;
            }
            self.held = Some(s);
            self.in_flight.pop_front();
        }
        self.held.as_ref()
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
}
