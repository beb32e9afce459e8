//! A fully resolved run: scenario, circumstance, controllers and gains, timing. Built from a
//! validated [`crate::config::RunConfig`]; turned into agents by [`RunSpec::agents`].

use crate::fleet::{Agent, Role};
use crate::scenario::{Circumstance, Scenario};
use control::{
    AttitudeGains, Controller, HinfDesign, HinfGains, HinfIDesign, HinfIGains, IbsGains, Law, NominalModel,
};
use nalgebra::Vector3;
use plant::{DisturbanceModel, Gusts, State, Vehicle, VehicleParams, Wind};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ControllerKind {
    #[serde(rename = "hinf")]
    Hinf,
    /// IBS with conditional integration against saturation.
    #[serde(rename = "ibs")]
    Ibs,
    /// H-infinity with integral action through a disturbance observer and a thrust-to-mass
    /// estimate (`control::hinf_i`).
    #[serde(rename = "hinf-i")]
    HinfI,
    /// IBS as the paper has it, its integral unprotected against saturation.
    #[serde(rename = "ibs-unprotected")]
    IbsUnprotected,
}

/// Every controller name, as the configuration, the CLI and missions spell them.
pub const CONTROLLERS: [&str; 4] = ["hinf", "ibs", "hinf-i", "ibs-unprotected"];

impl ControllerKind {
    pub const ALL: [ControllerKind; 4] = [Self::Hinf, Self::Ibs, Self::HinfI, Self::IbsUnprotected];

    /// Whether missions can fly it: the unprotected IBS exists for the paper's comparison
    /// offline and has no assignment on the wire.
    pub fn flies_missions(self) -> bool {
        self != Self::IbsUnprotected
    }
}

impl FromStr for ControllerKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.to_string() == s)
            .ok_or_else(|| format!("unknown controller {s:?} (expected one of {})", CONTROLLERS.join(", ")))
    }
}

impl fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Hinf => CONTROLLERS[0],
            Self::Ibs => CONTROLLERS[1],
            Self::HinfI => CONTROLLERS[2],
            Self::IbsUnprotected => CONTROLLERS[3],
        })
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct RunSpec {
    pub scenario: Scenario,
    pub circumstance: Circumstance,
    /// One per vehicle; index 0 is the leader.
    pub controllers: Vec<ControllerKind>,
    pub hinf_design: HinfDesign,
    /// Designed from `hinf_design`, or given and checked against it.
    pub hinf_gains: HinfGains,
    pub ibs_gains: IbsGains,
    /// hinf-i's design shares gamma and the weights of `hinf_design`; it adds the observer.
    pub hinf_i_design: HinfIDesign,
    /// Designed from `hinf_i_design`.
    pub hinf_i_gains: HinfIGains,
    pub duration_s: f64,
    pub dt_s: f64,
    /// Steps between the leader publishing a sample and a follower holding it.
    pub delay_steps: u64,
    /// The leader publishes every this many steps; followers sample-and-hold in between.
    pub exchange_every_steps: u64,
    /// Loss and jitter of every leader link (none unless a sweep sets them).
    pub link_faults: crate::fleet::LinkFaults,
    /// Nominal parameters: the controllers' model, and the plant's before the circumstance.
    pub params: VehicleParams,
    /// Wind on every vehicle, on top of the circumstance (MODEL.md section 7); none by default.
    pub wind: Option<Wind>,
    /// Gusts on every vehicle, each with its own stream ([`Gusts::for_vehicle`]); none by default.
    pub gusts: Option<Gusts>,
    /// A world that replaces the circumstance's vehicle conditions (campaigns sample one per
    /// run); `None` flies the circumstance.
    pub world: Option<World>,
    /// Whether the metrics include the empirical L2 gain, for which the undisturbed twin flies
    /// alongside ([`RunSpec::flies_twin`]). True unless a caller that never reads `l2_gain`
    /// turns it off (campaigns): every other metric is the same either way, bit for bit.
    pub l2_gain: bool,
}

/// One vehicle's true parameters, disturbances and start offset, chosen outside the named
/// circumstances (a campaign's sampled world).
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleWorld {
    pub truth: VehicleParams,
    pub disturbance: DisturbanceModel,
    /// Added to the scenario's start position of this vehicle.
    pub start_offset_m: Vector3<f64>,
}

/// Every vehicle's [`VehicleWorld`], leader first. The force pulses that the metrics track are
/// the leader's, as with the circumstances, so a world pulses its leader whenever it pulses
/// anyone.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    pub vehicles: Vec<VehicleWorld>,
}

impl RunSpec {
    /// The default study setup for a scenario: the default gains (MODEL.md sections 5 and 6), 1 kHz, no delay, one follower.
    pub fn new(
        scenario: Scenario,
        circumstance: Circumstance,
        controller: ControllerKind,
        followers: usize,
    ) -> Result<Self, control::GainError> {
        let params = VehicleParams::TABLE_I;
        let hinf_design = HinfDesign::default();
        let hinf_gains = hinf_design.design(&params.inertia_kg_m2)?;
        let hinf_i_design = HinfIDesign { hinf: hinf_design, ..HinfIDesign::default() };
        let hinf_i_gains = hinf_i_design.design(&params.inertia_kg_m2)?;
        Ok(Self {
            duration_s: scenario.duration_s,
            scenario,
            circumstance,
            controllers: vec![controller; followers + 1],
            hinf_design,
            hinf_gains,
            ibs_gains: IbsGains::default(),
            hinf_i_design,
            hinf_i_gains,
            dt_s: 1e-3,
            delay_steps: 0,
            exchange_every_steps: 1,
            link_faults: Default::default(),
            params,
            wind: None,
            gusts: None,
            world: None,
            l2_gain: true,
        })
    }

    /// Whether the run has disturbance signals (the circumstance's, wind or gusts).
    pub fn has_disturbance_signal(&self) -> bool {
        self.circumstance.has_disturbance_signal() || self.wind.is_some() || self.gusts.is_some()
    }

    /// Whether the undisturbed twin flies alongside: for the empirical L2 gain, when it is
    /// asked for ([`RunSpec::l2_gain`]) and there is a disturbance signal to measure it against.
    pub fn flies_twin(&self) -> bool {
        self.l2_gain && self.has_disturbance_signal()
    }

    /// Whether the pulse-free twin flies (for the pulse response): when the run has pulses.
    pub fn flies_pulse_free(&self) -> bool {
        !self.pulses().is_empty()
    }

    /// The step the pulse-free twin forks from the flown fleet: the first step any vehicle's
    /// force pulse covers. Up to it the two fleets are the same bit for bit: a pulse adds
    /// nothing to the force before its onset step (`plant::DisturbanceModel::force_at` skips
    /// it, not even `+ 0.0`), and nothing else in a step reads the pulses. So the twin is a
    /// copy of the flown fleet at this step, minus the pulses, and is not flown before it.
    /// `u64::MAX` when no vehicle has a pulse.
    pub fn pulse_fork_step(&self) -> u64 {
        self.agents(true)
            .iter()
            .flat_map(|a| a.disturbance.pulses.iter().map(|p| p.steps(self.dt_s).0))
            .min()
            .unwrap_or(u64::MAX)
    }

    /// The onset step of the last force pulse of any vehicle (0 when there is none): the
    /// pulse-free twin flies at least until that pulse has recovered.
    pub fn last_pulse_step(&self) -> u64 {
        self.agents(true)
            .iter()
            .flat_map(|a| a.disturbance.pulses.iter().map(|p| p.steps(self.dt_s).0))
            .max()
            .unwrap_or(0)
    }

    /// The force pulses of this run (the leader's: every pulsed circumstance pulses the
    /// leader), empty when there are none.
    pub fn pulses(&self) -> Vec<plant::ForcePulse> {
        if let Some(leader) = self.world.as_ref().and_then(|w| w.vehicles.first()) {
            return leader.disturbance.pulses.clone();
        }
        self.circumstance.for_vehicle(&self.scenario, true).disturbance.pulses
    }

    pub fn followers(&self) -> usize {
        self.controllers.len() - 1
    }

    pub fn steps(&self) -> u64 {
        (self.duration_s / self.dt_s).round() as u64
    }

    /// The attitude gains of a controller: hinf-i's own design, H-infinity's for the others.
    pub fn attitude_gains(&self, kind: ControllerKind) -> AttitudeGains {
        match kind {
            ControllerKind::HinfI => self.hinf_i_gains.attitude(),
            _ => self.hinf_gains.attitude(),
        }
    }

    pub fn law(&self, kind: ControllerKind) -> Law {
        match kind {
            ControllerKind::Hinf => Law::Hinf(self.hinf_gains),
            ControllerKind::Ibs => Law::Ibs(self.ibs_gains),
            ControllerKind::HinfI => Law::HinfI(self.hinf_i_gains),
            ControllerKind::IbsUnprotected => Law::IbsUnprotected(self.ibs_gains),
        }
    }

    /// The agents of this run; `disturbed = false` builds the undisturbed twin (same true
    /// parameters, no disturbance signals) used for the empirical L2 gain.
    pub fn agents(&self, disturbed: bool) -> Vec<Agent> {
        let mut starts = vec![(Role::Leader, self.scenario.leader_start)];
        starts.extend(
            self.scenario.followers(self.followers()).into_iter().map(|(g, p)| (Role::Follower(g), p)),
        );
        starts
            .into_iter()
            .zip(&self.controllers)
            .enumerate()
            .map(|(i, ((role, start), kind))| {
                let (truth, mut disturbance, start) =
                    match self.world.as_ref().and_then(|w| w.vehicles.get(i)) {
                        Some(w) => (w.truth, w.disturbance.clone(), start + w.start_offset_m),
                        None => {
                            let cond = self.circumstance.for_vehicle(&self.scenario, role == Role::Leader);
                            (
                                self.params.scaled(cond.body_factor).with_mass_factor(cond.mass_factor),
                                cond.disturbance,
                                start,
                            )
                        }
                    };
                if self.wind.is_some() {
                    disturbance.wind.clone_from(&self.wind);
                }
                if let Some(g) = self.gusts {
                    disturbance.gusts = Some(g.for_vehicle(i));
                }
                Agent {
                    vehicle: Vehicle::new(truth, State::at_rest(start, 0.0)),
                    controller: Controller::new(
                        self.law(*kind),
                        self.attitude_gains(*kind),
                        NominalModel::from(&self.params),
                        self.dt_s,
                    ),
                    disturbance: if disturbed { disturbance } else { Default::default() },
                    role,
                }
            })
            .collect()
    }
}
