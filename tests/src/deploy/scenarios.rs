//! The fault scenarios behind RELIABILITY.md's figures 1 to 3 and the chaos soak, shared by
//! `tests/tests/faults.rs` (one run each, in CI) and the `chaos` binary (seeded repetitions).
//!
//! A [`FleetLab`] is a [`Lab`] with the system in it: a router on the hub (a coordinator of an
//! unused prefix with `--listen`, as `runtime_coordinator_restart` does, so that the mission's
//! coordinator can be killed without taking the network down), the coordinator on `coord`, the
//! run recorder on `obs`, the operator's `swarm` commands on `ops`, and agents `a1`..`aN` (ids
//! 1..N), each in its own namespace. Each scenario flies one realtime mission (1 + 3 on
//! `path1`), injects its fault after the transient, and returns an [`Outcome`]: the timings
//! (ms) and every invariant violation found in the recording.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use wire::{AgentId, Role};

use super::faults::{wall_us, Signal};
use super::invariants::{self as inv, Command, Violation};
use super::netns::{snapshot, Lab, Lines, HUB_ADDR};
use super::record::{parse, Record};
use super::{binary, strings};

/// Mission time (s) at which a scenario's fault starts by default: after the 10 s transient and
/// 2 s of formation (the `chaos` binary adds a seeded offset).
pub const FAULT_AT_S: f64 = 12.0;

/// What one run measured.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    /// Named timings (ms) and distances (m): see each scenario.
    pub values: BTreeMap<&'static str, f64>,
    pub violations: Vec<Violation>,
}

impl Outcome {
    fn set(&mut self, name: &'static str, value: Option<f64>) {
        if let Some(v) = value {
            self.values.insert(name, v);
        } else {
            self.violations.push(Violation { at_us: 0, what: format!("{name}: never happened") });
        }
    }
}

#[allow(clippy::cast_precision_loss)] // microsecond differences far below 2^52
fn ms(from_us: u64, to_us: u64) -> f64 {
    (to_us as f64 - from_us as f64) / 1000.0
}

/// The lab with the system running in it.
pub struct FleetLab {
    pub lab: Lab,
    pub router: String,
    pub prefix: String,
    pub agents: Vec<u32>,
    pub recorder: Lines,
}

impl FleetLab {
    /// Router, coordinator, recorder and `agents` agents, all joined (the roster is full).
    pub fn start(tag: &str, agents: u32) -> Self {
        let names: Vec<String> = (1..=agents).map(|i| format!("a{i}")).collect();
        let mut hosts = vec!["coord", "obs", "ops"];
        hosts.extend(names.iter().map(String::as_str));
        let mut lab = Lab::new(&hosts);
        let router = format!("tcp/{HUB_ADDR}:7447");
        let prefix = format!("{tag}-{}", std::process::id());
        let quiet = [("RUST_LOG", "warn")];
        let router_prefix = format!("{prefix}-router");
        let coordinator = binary("coordinator");
        lab.spawn(
            "router",
            "hub",
            &coordinator,
            &strings(&["--prefix", &router_prefix, "--listen", &router]),
            &quiet,
        );
        lab.spawn(
            "coordinator",
            "coord",
            &coordinator,
            &strings(&["--prefix", &prefix, "--connect", &router]),
            &quiet,
        );
        let recorder = lab.spawn(
            "recorder",
            "obs",
            &binary("lab-recorder"),
            &strings(&["--connect", &router, "--prefix", &prefix]),
            &quiet,
        );
        for (i, name) in (1..=agents).zip(&names) {
            lab.spawn(
                name,
                name,
                &binary("agent"),
                &strings(&["--id", &i.to_string(), "--prefix", &prefix, "--connect", &router]),
                &quiet,
            );
        }
        let fleet = Self { lab, router, prefix, agents: (1..=agents).collect(), recorder };
        fleet.wait_roster(Duration::from_secs(40));
        fleet
    }

    /// The host (and process name) of agent `id`.
    #[must_use]
    pub fn host(id: u32) -> String {
        format!("a{id}")
    }

    /// Runs `swarm ARGS --connect ROUTER --prefix PREFIX` on `ops`: success, and its stdout
    /// followed by its stderr.
    pub fn swarm(&self, args: &[&str], timeout: Duration) -> (bool, String) {
        let mut all = strings(args);
        all.extend(strings(&["--connect", &self.router, "--prefix", &self.prefix]));
        let out = self.lab.run("ops", &binary("swarm"), &all, timeout);
        let text =
            format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
        (out.status.success(), text)
    }

    /// Agent ids in the coordinator's roster, or `None` when it does not answer.
    pub fn roster(&self) -> Option<Vec<u32>> {
        let (ok, out) = self.swarm(&["mission", "status", "--timeout-ms", "1000"], Duration::from_secs(5));
        ok.then(|| {
            out.lines()
                .filter_map(|l| l.trim().strip_prefix("agent "))
                .filter_map(|r| r.split_whitespace().next()?.parse().ok())
                .collect()
        })
    }

    /// Waits until the roster holds every agent; panics after `timeout`.
    pub fn wait_roster(&self, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while !self.roster().is_some_and(|r| self.agents.iter().all(|a| r.contains(a))) {
            assert!(Instant::now() < deadline, "the roster did not fill within {timeout:?}");
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// Everything recorded so far, in arrival order.
    #[must_use]
    pub fn log(&self) -> Vec<Record> {
        parse(&snapshot(&self.recorder))
    }

    /// Forgets what was recorded (between the missions of a soak).
    pub fn forget(&self) {
        self.recorder.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clear();
    }

    /// Starts a 1 + (N-1) mission of `duration_s`: when the start was acknowledged, the mission
    /// and its leader. Panics when refused.
    pub fn start_mission(&self, duration_s: f64) -> (u64, u64, u32) {
        let followers = (self.agents.len() - 1).to_string();
        let args = ["mission", "start", "--followers", &followers, "--duration-s", &duration_s.to_string()];
        let (ok, out) = self.swarm(&args, Duration::from_secs(15));
        let at = wall_us();
        assert!(ok, "mission start failed: {out}");
        parse_accepted(&out).map(|(m, l)| (at, m, l)).unwrap_or_else(|| panic!("no mission in {out:?}"))
    }

    /// Waits until some state of `mission` reached mission time `t_s`.
    pub fn wait_mission_time(&self, mission: u64, t_s: f64, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        loop {
            let lines = snapshot(&self.recorder);
            let tail: Vec<String> = lines.iter().rev().take(64).cloned().collect();
            if parse(&tail).iter().filter_map(Record::state).any(|s| s.mission == mission && s.time_s >= t_s)
            {
                return;
            }
            assert!(Instant::now() < deadline, "mission {mission} did not reach t = {t_s} s in {timeout:?}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// The invariants every run must keep, over the whole recording.
    #[must_use]
    pub fn invariants(&self, log: &[Record], commands: &[(u64, Command)]) -> Vec<Violation> {
        let mut v = inv::one_leader_per_epoch(log);
        v.extend(inv::never_two_leading(log, SUPERSEDED_LEAD_MAX_US));
        v.extend(inv::commands_applied(log, commands));
        if let Some((d, at_us, a, b)) = inv::min_separation(log).filter(|(d, ..)| *d < MIN_SEPARATION_M) {
            v.push(Violation { at_us, what: format!("agents {a} and {b} {d:.3} m apart") });
        }
        v
    }
}

/// The failsafe's default minimum separation (`wire::Failsafe::DEFAULT`), the invariant's bound.
pub const MIN_SEPARATION_M: f64 = wire::Failsafe::DEFAULT.min_separation_m;
/// How long a resumed or healed old leader may go on leading its superseded epoch (figure 1's
/// target for taking the new epoch).
pub const SUPERSEDED_LEAD_MAX_US: u64 = 500_000;

/// `accepted: mission M, epoch E, leader L` -> (M, L).
fn parse_accepted(out: &str) -> Option<(u64, u32)> {
    let line = out.lines().find(|l| l.starts_with("accepted: "))?;
    let num = |key: &str| line.split(key).nth(1)?.split(|c: char| !c.is_ascii_digit()).next()?.parse().ok();
    Some((num("mission ")?, u32::try_from(num("leader ")?).ok()?))
}

/// The followers of a mission with `leader` among `agents`.
fn followers(agents: &[u32], leader: u32) -> Vec<AgentId> {
    agents.iter().filter(|a| **a != leader).map(|a| AgentId(*a)).collect()
}

/// Figure 1: the leader is stopped (SIGSTOP) for `stop_s`, then continued. Values: `detect_ms`
/// (stop to `AgentLost`), `hold_ms` (the leader's last state to every follower holding),
/// `elect_ms` (stop to `LeaderChanged`), `take_epoch_ms` (continue to the old leader's first
/// state under the new epoch), `gave_up_ms` (continue to its first state no longer leading the
/// old epoch), `formation_after_m` (max formation error from 5 s after the continue to the end).
pub fn leader_stopped(fleet: &mut FleetLab, stop_s: f64, fault_at_s: f64) -> Outcome {
    leader_fault(fleet, stop_s, fault_at_s, LeaderFault::Stop)
}

/// Figure 2: the leader's link is cut for `cut_s`, then healed. Values as
/// [`leader_stopped`] but `take_epoch_ms` (`gave_up_ms` from the heal), plus `one_epoch_ms` (heal to one epoch
/// in force) and `formation_after_m` (max formation error from 5 s after the heal).
pub fn leader_partitioned(fleet: &mut FleetLab, cut_s: f64, fault_at_s: f64) -> Outcome {
    leader_fault(fleet, cut_s, fault_at_s, LeaderFault::Cut)
}

#[derive(Clone, Copy, PartialEq)]
enum LeaderFault {
    Stop,
    Cut,
}

fn leader_fault(fleet: &mut FleetLab, fault_s: f64, fault_at_s: f64, fault: LeaderFault) -> Outcome {
    let after_s = 10.0;
    let duration_s = fault_at_s + fault_s + after_s;
    let (started, mission, leader) = fleet.start_mission(duration_s);
    fleet.wait_mission_time(mission, fault_at_s, Duration::from_secs(60));
    let host = FleetLab::host(leader);
    let t0 = match fault {
        LeaderFault::Stop => fleet.lab.signal(&host, Signal::Stop),
        LeaderFault::Cut => {
            fleet.lab.cut(&host);
            wall_us()
        }
    };
    std::thread::sleep(Duration::from_secs_f64(fault_s));
    let t1 = match fault {
        LeaderFault::Stop => fleet.lab.signal(&host, Signal::Cont),
        LeaderFault::Cut => fleet.lab.heal(&host),
    };
    // Until the end of the mission and its completion event.
    let completed = std::time::Duration::from_secs_f64(after_s + 20.0);
    let deadline = Instant::now() + completed;
    while Instant::now() < deadline && !completion_seen(&fleet.log(), mission) {
        std::thread::sleep(Duration::from_millis(200));
    }
    let log = fleet.log();
    let mut out = Outcome::default();
    let old = AgentId(leader);
    let last = inv::last_state_before(&log, old, t0 + 1).unwrap_or(t0);
    out.set("detect_ms", inv::lost_at(&log, old, t0).map(|t| ms(t0, t)));
    out.set("hold_ms", inv::all_held(&log, &followers(&fleet.agents, leader), last).map(|t| ms(last, t)));
    let elected = inv::leader_changed(&log, t0);
    out.set("elect_ms", elected.map(|(t, ..)| ms(t0, t)));
    if let Some((_, _, epoch)) = elected {
        // A stopped leader is readmitted when continued; a cut-off one has landed by the heal
        // of a long partition, and holds after a short one (readmitted once it flies again).
        if fault == LeaderFault::Stop {
            out.set("take_epoch_ms", inv::took_epoch(&log, old, epoch, t1).map(|t| ms(t1, t)));
        }
        out.set("gave_up_ms", inv::gave_up_lead(&log, old, epoch, t1).map(|t| ms(t1, t)));
    }
    let end = log.last().map_or(t1, |r| r.t_us);
    if fault == LeaderFault::Cut {
        out.set("one_epoch_ms", inv::one_epoch_from(&log, mission, t1, end).map(|t| ms(t1, t)));
    }
    out.set("formation_after_m", inv::formation_error(&log, t1 + 5_000_000, end).map(|e| e.max_m));
    out.violations.extend(fleet.invariants(&log, &[(started, Command::Start { mission })]));
    if !completion_seen(&log, mission) {
        out.violations.push(Violation { at_us: end, what: format!("mission {mission} did not complete") });
    }
    out
}

fn completion_seen(log: &[Record], mission: u64) -> bool {
    log.iter().rev().filter_map(Record::event).any(|e| e.mission == mission && inv::ended(&e.kind))
}

/// Figure 3: the coordinator is killed (SIGKILL) for `down_s`, then restarted; the client
/// retries its start after the restart, which must find the running mission and not start a
/// second. Values: `drift_m` (max follower formation error while it is down),
/// `leader_drift_m` (max distance of the leader from its path meanwhile), `roster_ms` (restart to
/// every agent joined again), `leader_role_lost` (1 if the leader stopped leading meanwhile).
pub fn coordinator_killed(fleet: &mut FleetLab, down_s: f64, fault_at_s: f64) -> Outcome {
    let duration_s = fault_at_s + down_s + 10.0;
    let (started, mission, leader) = fleet.start_mission(duration_s);
    fleet.wait_mission_time(mission, fault_at_s, Duration::from_secs(60));
    let t0 = fleet.lab.signal("coordinator", Signal::Kill);
    std::thread::sleep(Duration::from_secs_f64(down_s));
    let t1 = fleet.lab.restart("coordinator");
    let mut out = Outcome::default();
    // The client's retry of the start it sent before: refused (the mission runs), never a second.
    let followers_n = (fleet.agents.len() - 1).to_string();
    let retry = ["mission", "start", "--followers", &followers_n, "--duration-s", &duration_s.to_string()];
    // Retried until the new coordinator answers at all (a client's retry loop).
    let deadline = Instant::now() + Duration::from_secs(20);
    let (retried, reply) = loop {
        let (ok, reply) = fleet.swarm(&retry, Duration::from_secs(10));
        if ok || reply.contains("refused: ") || Instant::now() > deadline {
            break (ok, reply);
        }
    };
    if !reply.contains("refused: ") {
        out.violations
            .push(Violation { at_us: t1, what: format!("the retried start was not refused: {reply}") });
    }
    let deadline = Instant::now() + Duration::from_secs(40);
    while Instant::now() < deadline && !completion_seen(&fleet.log(), mission) {
        std::thread::sleep(Duration::from_millis(200));
    }
    let log = fleet.log();
    out.set("drift_m", inv::formation_error(&log, t0, t1).map(|e| e.max_m));
    let path = sim::scenario::Scenario::named("path1").expect("path1").reference;
    let reference = |t_s: f64| {
        let p = path.sample(t_s).p;
        [p[0], p[1], p[2]]
    };
    out.set("leader_drift_m", inv::leader_path_error(&log, t0, t1, reference));
    let ids: Vec<AgentId> = fleet.agents.iter().map(|a| AgentId(*a)).collect();
    out.set("roster_ms", inv::all_joined(&log, &ids, t1).map(|t| ms(t1, t)));
    let led_throughout = log
        .iter()
        .filter(|r| r.t_us >= t0 && r.t_us < t1)
        .filter_map(Record::state)
        .filter(|s| s.agent == AgentId(leader))
        .all(|s| s.role == Role::Leader && s.mode == wire::Mode::Flying);
    out.values.insert("leader_role_lost", if led_throughout { 0.0 } else { 1.0 });
    let mut commands = vec![(started, Command::Start { mission })];
    if retried {
        if let Some((second, _)) = parse_accepted(&reply) {
            out.violations
                .push(Violation { at_us: t1, what: format!("the retried start was accepted: {second}") });
            commands.push((t1, Command::Start { mission: second }));
        }
    }
    out.violations.extend(fleet.invariants(&log, &commands));
    if !completion_seen(&log, mission) {
        out.violations.push(Violation { at_us: t1, what: format!("mission {mission} did not complete") });
    }
    out
}

/// A fault of the chaos soak, with how long it lasts (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SoakFault {
    LeaderStop(f64),
    LeaderCut(f64),
    FollowerStop(f64),
    FollowerCut(f64),
    /// A follower crashes (SIGKILL) and is restarted after the duration.
    FollowerCrash(f64),
    CoordinatorKill(f64),
    /// A follower's link limited to 64 kbit/s both ways (`tbf`; netem where the kernel has it
    /// could add delay and loss here).
    FollowerThrottled(f64),
}

/// A small seeded generator (splitmix64): the soak's plan is a pure function of its seed.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    #[must_use]
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        #[allow(clippy::cast_precision_loss)] // 53 random bits
        let unit = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * unit
    }
}

/// The `n`-th fault of the soak of `seed` and when (mission time, s) it starts: the same for
/// the same seed, every time.
#[must_use]
pub fn soak_fault(seed: u64, n: u64) -> (f64, SoakFault) {
    let mut rng = Rng::new(seed ^ n.wrapping_mul(0xA24B_AED4_963E_E407));
    let at_s = rng.uniform(FAULT_AT_S, FAULT_AT_S + 4.0);
    let long = rng.uniform(2.0, 10.0);
    let fault = match rng.next_u64() % 7 {
        0 => SoakFault::LeaderStop(long),
        1 => SoakFault::LeaderCut(long),
        2 => SoakFault::FollowerStop(long),
        3 => SoakFault::FollowerCut(long),
        4 => SoakFault::FollowerCrash(long),
        5 => SoakFault::CoordinatorKill(long),
        _ => SoakFault::FollowerThrottled(long),
    };
    (at_s, fault)
}

/// One mission of the soak with `fault` injected at `at_s`; the recording is checked, then
/// forgotten. The victim follower is the highest id.
pub fn soak_mission(fleet: &mut FleetLab, at_s: f64, fault: SoakFault) -> Outcome {
    fleet.wait_roster(Duration::from_secs(60));
    fleet.forget();
    let outcome = match fault {
        SoakFault::LeaderStop(d) => leader_fault(fleet, d, at_s, LeaderFault::Stop),
        SoakFault::LeaderCut(d) => leader_fault(fleet, d, at_s, LeaderFault::Cut),
        SoakFault::CoordinatorKill(d) => coordinator_killed(fleet, d, at_s),
        SoakFault::FollowerStop(d)
        | SoakFault::FollowerCut(d)
        | SoakFault::FollowerCrash(d)
        | SoakFault::FollowerThrottled(d) => follower_fault(fleet, d, at_s, fault),
    };
    fleet.forget();
    outcome
}

fn follower_fault(fleet: &mut FleetLab, fault_s: f64, at_s: f64, fault: SoakFault) -> Outcome {
    let duration_s = at_s + fault_s + 10.0;
    let (started, mission, leader) = fleet.start_mission(duration_s);
    let victim = fleet.agents.iter().copied().filter(|a| *a != leader).max().expect("a follower");
    let host = FleetLab::host(victim);
    fleet.wait_mission_time(mission, at_s, Duration::from_secs(60));
    match fault {
        SoakFault::FollowerStop(_) => drop(fleet.lab.signal(&host, Signal::Stop)),
        SoakFault::FollowerCut(_) => fleet.lab.cut(&host),
        SoakFault::FollowerCrash(_) => drop(fleet.lab.signal(&host, Signal::Kill)),
        _ => {
            let throttle = super::faults::Netem { rate_kbit: Some(64), ..super::faults::Netem::default() };
            if let Err(e) = fleet.lab.impair(&host, super::faults::Direction::Both, &throttle) {
                panic!("rate limit: {e}");
            }
        }
    }
    std::thread::sleep(Duration::from_secs_f64(fault_s));
    match fault {
        SoakFault::FollowerStop(_) => drop(fleet.lab.signal(&host, Signal::Cont)),
        SoakFault::FollowerCut(_) => drop(fleet.lab.heal(&host)),
        SoakFault::FollowerCrash(_) => drop(fleet.lab.restart(&host)),
        _ => drop(fleet.lab.clear(&host)),
    }
    let deadline = Instant::now() + Duration::from_secs(30);
    while Instant::now() < deadline && !completion_seen(&fleet.log(), mission) {
        std::thread::sleep(Duration::from_millis(200));
    }
    let log = fleet.log();
    let mut out = Outcome::default();
    out.violations.extend(fleet.invariants(&log, &[(started, Command::Start { mission })]));
    if !completion_seen(&log, mission) {
        out.violations
            .push(Violation { at_us: wall_us(), what: format!("mission {mission} did not complete") });
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_accepted_reply_gives_mission_and_leader() {
        assert_eq!(super::parse_accepted("accepted: mission 3, epoch 1, leader 2\n"), Some((3, 2)));
        assert_eq!(super::parse_accepted("refused: busy"), None);
    }

    #[test]
    fn the_soak_plan_is_a_function_of_its_seed() {
        let plan = |seed| (0..20).map(|n| super::soak_fault(seed, n)).collect::<Vec<_>>();
        assert_eq!(plan(7), plan(7));
        assert_ne!(plan(7), plan(8));
        let kinds: std::collections::BTreeSet<String> = plan(7)
            .iter()
            .map(|(_, f)| format!("{f:?}").split('(').next().unwrap_or("").to_string())
            .collect();
        assert!(kinds.len() >= 5, "20 faults cover most kinds: {kinds:?}");
        for (at_s, _) in plan(7) {
            assert!((super::FAULT_AT_S..super::FAULT_AT_S + 4.0).contains(&at_s));
        }
    }
}
