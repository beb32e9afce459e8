//! The agent's flight mode and failsafe ladder as a pure state machine: what happened goes in
//! (`handle_*`, each with the mission time `now_s`), what the rotors do this step comes out of
//! [`ModeMachine::guide`], and the events to publish from [`ModeMachine::poll_event`]. No
//! clock, no network: the stepping thread (`stepper`) feeds it and moves the bytes.
//!
//! The ladder (README, failsafe table):
//! - **Hold**: the leader's state is too old (the stepper decides from `leader_timeout_ms`), a
//!   realtime leader hears none of its members for as long (isolated), a neighbour is
//!   predicted closer than `min_separation_m`, the target would leave the geofence
//!   (`on_breach = hold`), or the controller's command was not finite. Hover in place (at the
//!   boundary, for the geofence; backed off from a neighbour nearer than the separation
//!   hysteresis, so that two holding agents part instead of holding for ever). A neighbour that
//!   went silent is an obstacle where it was last seen for as long as it may be aloft
//!   ([`Aloft`]).
//! - **Land**: after `land_after_ms` in a hold for a stale leader, isolation or a fault, on an
//!   e-stop (or land command), on a breach with `on_breach = land | abort`: descend at
//!   `land_speed_mps` to the ground, then idle the rotors (`Landed`). An e-stop with `Cut`
//!   idles them at once and the vehicle falls. Landing and Landed latch: only a newer mission lifts off again.
//!
//! Mission time rather than a wall clock makes a lockstep run decide the same way every time.

use std::collections::VecDeque;

use control::Target;
use nalgebra::Vector3;
use plant::State;
use wire::{AgentId, BreachAction, EStopAction, EventKind, Failsafe, Geofence, LandReason, Mode};

/// Look-ahead of the separation check (s): a neighbour whose distance, shrinking at the
/// current closing speed, would drop below `min_separation_m` within this time stops the
/// agent now, before the separation is violated.
pub const SEPARATION_HORIZON_S: f64 = 0.5;
/// A separation hold ends once every neighbour is predicted at least this many times
/// `min_separation_m` away (hysteresis, so two agents do not alternate hold and approach).
pub const SEPARATION_CLEAR_FACTOR: f64 = 2.0;
/// Where a vehicle is taken to stop for the geofence: `BRAKE_S` ahead at its velocity (s).
/// The translational law's closed loop is about critically damped at 2 rad/s (SPEC gains),
/// whose stop from speed `v` at a target `0.3 v` ahead overshoots it by under `0.02 v`.
pub const BRAKE_S: f64 = 0.3;
/// The descent target goes this far below the ground (m), so the vehicle touches down with
/// its rate of descent instead of hovering just above the ground.
pub const LAND_BELOW_M: f64 = 0.1;

/// Why an agent holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoldReason {
    /// A follower's newest leader state is older than `leader_timeout_ms`.
    LeaderStale,
    /// A realtime leader heard no member of its mission for `leader_timeout_ms`: cut off, it
    /// stops rather than fly a reference the coordinator, which lost it, gives a new leader.
    Isolated,
    Separation {
        neighbour: AgentId,
    },
    Geofence,
    /// The controller's command was not finite; the flight core flew hover thrust.
    Fault,
}

/// What the rotors do this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Guidance {
    /// Run the controller against this target.
    Fly(Target),
    /// Rotors idle (landed, or cut).
    Idle,
}

/// A neighbour's newest state as the agent received it, brought to the agent's mission time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    pub agent: AgentId,
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    /// Its states stopped coming ([`Aloft`]): it is taken to be anywhere between where it was
    /// last seen and the ground below, standing still, since its own ladder may be landing it.
    pub silent: bool,
}

/// A neighbour's states lagging the agent's mission time by more than this (s) say it went
/// silent: its process stopped or its link is cut, and it may still be in the air where it was
/// last seen, invisible to a check of fresh states only. Longer than a lockstep tick window
/// (1 s of flight), whose agents may be that far apart while all of them are alive.
pub const SILENT_AFTER_S: f64 = 1.5;
/// Margin of [`Aloft::bound_s`] over the silent vehicle's own ladder (s).
pub const ALOFT_MARGIN_S: f64 = 1.0;

/// How long a neighbour that went silent may still be in the air after its last state, if its
/// own ladder works: it holds once its leader (or, leading, everyone) is `leader_timeout_ms`
/// stale, lands `land_after_ms` later and descends at `land_speed_mps`. The mission's
/// parameters are every member's, so the agent knows its neighbours' from its own assignment.
/// A process that stands still (stopped, not cut off) does not land: it is protected for this
/// long only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aloft {
    hold_s: f64,
    land_speed_mps: f64,
}

impl Aloft {
    #[must_use]
    pub fn new(params: &Failsafe, leader_timeout_ms: u32) -> Self {
        let hold_s = (f64::from(leader_timeout_ms) + f64::from(params.land_after_ms)) * 1e-3;
        Self { hold_s, land_speed_mps: params.land_speed_mps }
    }

    /// Mission time (s) a vehicle last seen at height `z_m` may stay aloft after that state.
    #[must_use]
    pub fn bound_s(&self, z_m: f64) -> f64 {
        self.hold_s + z_m.max(0.0) / self.land_speed_mps + ALOFT_MARGIN_S
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Waiting,
    Flying,
    Hold { reason: HoldReason, since_s: f64, at: Target },
    Landing { reason: LandReason, since_s: f64, from: Vector3<f64>, psi_rad: f64 },
    Landed,
    Done,
}

/// One agent's mode for one mission.
#[derive(Debug, Clone)]
pub struct ModeMachine {
    agent: AgentId,
    params: Failsafe,
    phase: Phase,
    events: VecDeque<EventKind>,
}

fn outside(fence: &Geofence, p: &Vector3<f64>) -> bool {
    (0..3).any(|i| p[i] < fence.min_m[i] || p[i] > fence.max_m[i])
}

fn clamp_into(fence: &Geofence, p: &Vector3<f64>) -> Vector3<f64> {
    Vector3::from_fn(|i, _| p[i].clamp(fence.min_m[i], fence.max_m[i]))
}

/// The point of the neighbour nearest to `here`: where it is, or for a silent one the nearest
/// point of the column below where it was last seen.
fn nearest_point(here: &State, n: &Neighbour) -> Vector3<f64> {
    let mut at = n.p;
    if n.silent {
        at.z = here.p.z.clamp(plant::GROUND_Z_M.min(n.p.z), n.p.z);
    }
    at
}

/// The neighbour's distance and that distance after [`SEPARATION_HORIZON_S`] at the current
/// closing speed (never more than now). A silent neighbour is the column from where it was
/// last seen down to the ground, so the distance is to its nearest point.
fn predicted_distance_m(here: &State, n: &Neighbour) -> (f64, f64) {
    let r = nearest_point(here, n) - here.p;
    let d = r.norm();
    if d == 0.0 {
        return (0.0, 0.0);
    }
    let closing_mps = -(r.dot(&(n.v - here.v))) / d;
    (d, d - closing_mps.max(0.0) * SEPARATION_HORIZON_S)
}

/// Where a separation hold moves to from `here`: away from every neighbour nearer than
/// `clear_m`, by what it lacks (at most `clear_m` in all); `None` when none is that near.
fn back_off(here: &State, neighbours: &[Neighbour], clear_m: f64) -> Option<Vector3<f64>> {
    let mut away = Vector3::zeros();
    for n in neighbours {
        let (d, _) = predicted_distance_m(here, n);
        if d < clear_m {
            let from = here.p - nearest_point(here, n);
            // Exactly on it: up, the one way that cannot be into the ground.
            let unit = if d > 0.0 { from / d } else { Vector3::z() };
            away += unit * (clear_m - d);
        }
    }
    let norm = away.norm();
    (norm > 0.0).then(|| if norm > clear_m { away * (clear_m / norm) } else { away })
}

impl ModeMachine {
    /// Assigned, not started yet.
    #[must_use]
    pub fn new(agent: AgentId, params: Failsafe) -> Self {
        Self { agent, params, phase: Phase::Waiting, events: VecDeque::new() }
    }

    // ---- getters

    #[must_use]
    pub fn mode(&self) -> Mode {
        match self.phase {
            Phase::Waiting => Mode::Waiting,
            Phase::Flying => Mode::Flying,
            Phase::Hold { .. } => Mode::Hold,
            Phase::Landing { .. } => Mode::Landing,
            Phase::Landed => Mode::Landed,
            Phase::Done => Mode::Done,
        }
    }

    #[must_use]
    pub fn hold_reason(&self) -> Option<HoldReason> {
        match self.phase {
            Phase::Hold { reason, .. } => Some(reason),
            _ => None,
        }
    }

    /// Whether the vehicle is in the air under control of this machine (its steps run).
    #[must_use]
    pub fn is_stepping(&self) -> bool {
        matches!(self.phase, Phase::Flying | Phase::Hold { .. } | Phase::Landing { .. })
    }

    /// Landing or landed: the failsafe owns the vehicle until a newer mission.
    #[must_use]
    pub fn is_down(&self) -> bool {
        matches!(self.phase, Phase::Landing { .. } | Phase::Landed)
    }

    /// The next event to publish.
    pub fn poll_event(&mut self) -> Option<EventKind> {
        self.events.pop_front()
    }

    // ---- what happened

    /// The mission runs (realtime `Running`, or the first lockstep tick).
    pub fn handle_start(&mut self) {
        if self.phase == Phase::Waiting {
            self.phase = Phase::Flying;
        }
    }

    /// A later epoch of the same mission: a hold ends (the new assignment is a new target);
    /// landing does not.
    pub fn handle_reassigned(&mut self, params: Failsafe) {
        self.params = params;
        if matches!(self.phase, Phase::Hold { .. }) {
            self.resume();
        }
    }

    /// The stepper's verdict on the leader's newest state (realtime followers, each wake).
    pub fn handle_leader(&mut self, now_s: f64, here: &State, stale: bool) {
        self.handle_silence(now_s, here, HoldReason::LeaderStale, stale);
    }

    /// The stepper's verdict on a realtime leader's members (each wake): none heard for
    /// `leader_timeout_ms`.
    pub fn handle_isolation(&mut self, now_s: f64, here: &State, isolated: bool) {
        self.handle_silence(now_s, here, HoldReason::Isolated, isolated);
    }

    /// A hold for `reason` while `silent`, ended when it is not; the wire event is the same
    /// `Hold` for both reasons (a follower's leader, a leader's members).
    fn handle_silence(&mut self, now_s: f64, here: &State, reason: HoldReason, silent: bool) {
        match self.phase {
            Phase::Flying if silent => {
                self.hold(now_s, reason, Target::hold(here.p, here.zeta[2]));
                self.events.push_back(EventKind::Hold(self.agent));
            }
            Phase::Hold { reason: held, .. } if held == reason && !silent => self.resume(),
            _ => {}
        }
    }

    /// An e-stop (or land command) that concerns this agent.
    pub fn handle_estop(&mut self, now_s: f64, here: &State, action: EStopAction) {
        let reason = match action {
            EStopAction::Land => LandReason::EStop,
            EStopAction::Cut => LandReason::Cut,
        };
        match self.phase {
            Phase::Landed | Phase::Done => {}
            Phase::Landing { reason: LandReason::Cut, .. } => {}
            Phase::Landing { .. } if reason != LandReason::Cut => {}
            _ => self.land(now_s, here, reason),
        }
    }

    /// The neighbours' newest states. A neighbour predicted within `min_separation_m` stops a
    /// flying agent; a separation hold ends when all are clear by the hysteresis factor.
    pub fn handle_neighbours(&mut self, now_s: f64, here: &State, neighbours: &[Neighbour]) {
        let min_m = self.params.min_separation_m;
        match self.phase {
            Phase::Flying => {
                let closest = neighbours
                    .iter()
                    .map(|n| (n.agent, predicted_distance_m(here, n)))
                    .filter(|(_, (_, predicted))| *predicted < min_m)
                    .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1));
                if let Some((neighbour, (distance_m, _))) = closest {
                    self.hold(
                        now_s,
                        HoldReason::Separation { neighbour },
                        Target::hold(here.p, here.zeta[2]),
                    );
                    self.events.push_back(EventKind::SeparationViolation {
                        agent: self.agent,
                        neighbour,
                        distance_m,
                    });
                }
            }
            Phase::Hold { reason: HoldReason::Separation { neighbour }, since_s, at } => {
                let clear = min_m * SEPARATION_CLEAR_FACTOR;
                if neighbours.iter().all(|n| predicted_distance_m(here, n).1 >= clear) {
                    self.resume();
                } else if let Some(away) = back_off(here, neighbours, clear) {
                    // Two agents holding closer than `clear` would never clear: both back off.
                    let mut at = at;
                    at.p = match &self.params.geofence {
                        Some(fence) => clamp_into(fence, &(here.p + away)),
                        None => here.p + away,
                    };
                    let reason = HoldReason::Separation { neighbour };
                    self.phase = Phase::Hold { reason, since_s, at };
                }
            }
            _ => {}
        }
    }

    /// The flight core flew hover thrust instead of a non-finite command.
    pub fn handle_fault(&mut self, now_s: f64, here: &State) {
        if matches!(self.phase, Phase::Flying | Phase::Hold { .. })
            && self.hold_reason() != Some(HoldReason::Fault)
        {
            self.hold(now_s, HoldReason::Fault, Target::hold(here.p, here.zeta[2]));
            self.events.push_back(EventKind::Hold(self.agent));
        }
    }

    /// The mission is over (its last step, `Completed` or `Aborted`). A landing goes on.
    pub fn handle_finished(&mut self) {
        if matches!(self.phase, Phase::Waiting | Phase::Flying | Phase::Hold { .. }) {
            self.phase = Phase::Done;
        }
    }

    // ---- what to do

    /// What the rotors do at mission time `now_s` with the vehicle in `here`, given `track`,
    /// the target of normal flight (the reference or the formation spot). Checks the geofence,
    /// the hold timeout and the touchdown, so call it once per control step.
    pub fn guide(&mut self, now_s: f64, here: &State, track: Target) -> Guidance {
        match self.phase {
            Phase::Waiting | Phase::Done => Guidance::Fly(track),
            Phase::Flying => match self.breach(now_s, here, &track) {
                Some(guidance) => guidance,
                None => Guidance::Fly(track),
            },
            Phase::Hold { reason: HoldReason::Geofence, at, .. } => {
                let braking = here.p + here.v * BRAKE_S;
                let inside = self.params.geofence.is_none_or(|f| {
                    !outside(&f, &track.p) && !outside(&f, &here.p) && !outside(&f, &braking)
                });
                if inside {
                    self.resume();
                    return Guidance::Fly(track);
                }
                Guidance::Fly(at)
            }
            Phase::Hold { reason, since_s, at } => {
                let timed =
                    matches!(reason, HoldReason::LeaderStale | HoldReason::Isolated | HoldReason::Fault);
                if timed && (now_s - since_s) * 1e3 >= f64::from(self.params.land_after_ms) {
                    self.land(now_s, here, LandReason::HoldTimeout);
                    return self.guide(now_s, here, track);
                }
                Guidance::Fly(at)
            }
            Phase::Landing { reason, since_s, from, psi_rad } => {
                // The plant's ground contact puts a touching vehicle exactly on the ground.
                if here.p[2] <= plant::GROUND_Z_M {
                    self.phase = Phase::Landed;
                    self.events.push_back(EventKind::Landed(self.agent));
                    return Guidance::Idle;
                }
                if reason == LandReason::Cut {
                    return Guidance::Idle;
                }
                Guidance::Fly(self.descent(now_s - since_s, from, psi_rad))
            }
            Phase::Landed => Guidance::Idle,
        }
    }

    /// The landing target `t_s` after it began from `from`: straight down at `land_speed_mps`
    /// to [`LAND_BELOW_M`] under the ground.
    fn descent(&self, t_s: f64, from: Vector3<f64>, psi_rad: f64) -> Target {
        let speed = self.params.land_speed_mps;
        let floor = plant::GROUND_Z_M - LAND_BELOW_M;
        let z = (from[2] - speed * t_s.max(0.0)).max(floor);
        let vz = if z > floor { -speed } else { 0.0 };
        Target {
            p: Vector3::new(from[0], from[1], z),
            v: Vector3::new(0.0, 0.0, vz),
            a: Vector3::zeros(),
            psi_rad,
        }
    }

    /// A flying agent whose target, position or braking point ([`BRAKE_S`] ahead) is outside
    /// the fence stops at the boundary: where its braking point or else its target crosses it.
    fn breach(&mut self, now_s: f64, here: &State, track: &Target) -> Option<Guidance> {
        let fence = self.params.geofence?;
        let braking = here.p + here.v * BRAKE_S;
        let escaping = if outside(&fence, &braking) {
            braking
        } else if outside(&fence, &track.p) {
            track.p
        } else if outside(&fence, &here.p) {
            here.p
        } else {
            return None;
        };
        let at = clamp_into(&fence, &escaping);
        self.events.push_back(EventKind::GeofenceBreach {
            agent: self.agent,
            position_m: at.into(),
            action: fence.on_breach,
        });
        match fence.on_breach {
            BreachAction::Hold => self.hold(now_s, HoldReason::Geofence, Target::hold(at, track.psi_rad)),
            BreachAction::Land | BreachAction::Abort => {
                let stop = State { p: Vector3::new(at[0], at[1], here.p[2].min(at[2])), ..*here };
                self.land(now_s, &stop, LandReason::Geofence);
            }
        }
        Some(self.guide(now_s, here, *track))
    }

    fn hold(&mut self, now_s: f64, reason: HoldReason, at: Target) {
        self.phase = Phase::Hold { reason, since_s: now_s, at };
    }

    fn resume(&mut self) {
        self.phase = Phase::Flying;
        self.events.push_back(EventKind::Resumed(self.agent));
    }

    fn land(&mut self, now_s: f64, here: &State, reason: LandReason) {
        self.phase = Phase::Landing { reason, since_s: now_s, from: here.p, psi_rad: here.zeta[2] };
        self.events.push_back(EventKind::Landing { agent: self.agent, reason });
    }
}

#[cfg(test)]
mod tests;
