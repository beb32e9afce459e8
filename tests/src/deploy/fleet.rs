//! A realtime fleet in a [`Lab`], for the delay and loss sweeps of issue 12 (figures 4 and 5,
//! `tests/tests/reliability_netns.rs`, `RELIABILITY.md`).
//!
//! The coordinator (the router) runs on the hub; the leader (`lead`, agent 1) and each follower
//! (`f1`.., agents 2..) in their own namespace, and `ops` holds `swarm watch` (every state,
//! printed) and the `swarm mission` commands. The leader reaches the router through
//! `link-delay` (`tests/src/bin/link-delay.rs`) in its own namespace, which delays what the
//! leader *sends* (`delay +- 20 %`, changed on the fly): the leader's states reach the followers
//! late, while assignments and the `Running` event reach the leader at once, so the followers'
//! and the leader's mission clocks start together and the delay a follower sees is the link's,
//! as the offline runner's `delay_steps` is. (A relay because it delays the byte stream as the
//! offline runner delays samples, not packets; [`FleetLab::netem`] puts packet loss on a link,
//! with netem or `link-netem`.)
//!
//! The formation error is computed as the offline metrics compute it (MODEL.md section 8): a
//! follower's state at step `k` against the spot that the leader's state of the same step puts
//! it at, so delay and loss show up as error; `swarm watch` prints positions to the millimetre.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use control::{follower_target, Geometry, LeaderSample};
use nalgebra::Vector3;

use super::netns::{self, snapshot, Lab, Lines};
use super::{binary, strings};

/// The leader's agent id.
pub const LEADER: u32 = 1;

/// Left out of the formation error after a leader change: the re-formed swarm's transient.
pub const SETTLE_S: f64 = 5.0;

/// One state line of `swarm watch`.
#[derive(Debug, Clone, PartialEq)]
pub struct Seen {
    pub time_s: f64,
    pub agent: u32,
    pub role: String,
    pub mode: String,
    pub epoch: u64,
    pub p_m: [f64; 3],
    pub psi_rad: f64,
}

/// Parses `t 12.340 s  agent 2 Follower Flying epoch 3 p (1.000, 2.000, 1.000) psi 0.000 ...`.
pub fn parse_state(line: &str) -> Option<Seen> {
    let w: Vec<&str> = line.split_whitespace().collect();
    if w.first() != Some(&"t") || w.get(3) != Some(&"agent") {
        return None;
    }
    let after = |tag: &str| w.iter().position(|x| *x == tag).map(|i| i + 1);
    let num = |i: usize| w.get(i)?.parse::<f64>().ok();
    // `p (  1.000, -2.500,  1.250)`: the numbers between the parentheses.
    let inside = line.split_once(" p (")?.1.split_once(')')?.0;
    let p: Vec<f64> = inside.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().ok()?;
    Some(Seen {
        time_s: w.get(1)?.parse().ok()?,
        agent: w.get(4)?.parse().ok()?,
        role: (*w.get(5)?).to_string(),
        mode: (*w.get(6)?).to_string(),
        epoch: w.get(after("epoch")?)?.parse().ok()?,
        p_m: <[f64; 3]>::try_from(p).ok()?,
        psi_rad: num(after("psi")?)?,
    })
}

/// The after-transient formation RMSE of every follower (worst one), offline's definition:
/// follower states paired with the leader's state of the same step. `None` without pairs.
pub fn formation_rmse_after(
    seen: &[Seen],
    geometries: &BTreeMap<u32, Geometry>,
    transient_s: f64,
) -> Option<f64> {
    let step = |t: f64| (t * 1000.0).round() as i64;
    let leader: BTreeMap<i64, &Seen> = seen
        .iter()
        .filter(|s| s.agent == LEADER && s.mode == "Flying")
        .map(|s| (step(s.time_s), s))
        .collect();
    let mut worst: Option<f64> = None;
    for (id, g) in geometries {
        let (mut sum, mut n) = (0.0, 0u64);
        let flown =
            |s: &&Seen| s.agent == *id && s.time_s >= transient_s && (s.mode == "Flying" || s.mode == "Hold");
        for s in seen.iter().filter(flown) {
            let Some(l) = leader.get(&step(s.time_s)) else { continue };
            let sample =
                LeaderSample { p: Vector3::from(l.p_m), psi_rad: l.psi_rad, ..LeaderSample::default() };
            let e = (follower_target(g, &sample).p - Vector3::from(s.p_m)).norm();
            sum += e * e;
            n += 1;
        }
        if n > 0 {
            let rmse = (sum / n as f64).sqrt();
            worst = Some(worst.map_or(rmse, |w| w.max(rmse)));
        }
    }
    worst
}

/// The formation RMSE with roles as flown (worst follower): at each step the leader is the
/// agent flying as `Leader`, and the followers fill `slots` in id order, as the coordinator
/// assigns them, also after a leader change. The first `transient_s` of the mission and the
/// `settle_s` after each leader change are left out (the re-formed swarm's own transient);
/// [`leader_changes`] says how many there were. `None` without pairs.
pub fn formation_rmse_settled(
    seen: &[Seen],
    slots: &[Geometry],
    transient_s: f64,
    settle_s: f64,
) -> Option<f64> {
    let step = |t: f64| (t * 1000.0).round() as i64;
    let mut by_step: BTreeMap<i64, Vec<&Seen>> = BTreeMap::new();
    for s in seen {
        by_step.entry(step(s.time_s)).or_default().push(s);
    }
    let (mut leader_id, mut settled_from, mut epoch_seen) = (None, transient_s, 0);
    let mut sums: BTreeMap<u32, (f64, u64)> = BTreeMap::new();
    for states in by_step.values() {
        let Some(leader) =
            states.iter().filter(|s| s.role == "Leader" && s.mode == "Flying").max_by_key(|s| s.epoch)
        else {
            continue;
        };
        // A state of an epoch older than one already seen is the old leader's, late: not a pair.
        if leader.epoch < epoch_seen {
            continue;
        }
        epoch_seen = leader.epoch;
        if leader_id.is_some_and(|id| id != leader.agent) {
            settled_from = settled_from.max(leader.time_s + settle_s);
        }
        leader_id = Some(leader.agent);
        if leader.time_s < settled_from {
            continue;
        }
        let mut followers: Vec<&&Seen> = states
            .iter()
            .filter(|s| s.role == "Follower" && (s.mode == "Flying" || s.mode == "Hold"))
            .collect();
        followers.sort_by_key(|s| s.agent);
        let sample =
            LeaderSample { p: Vector3::from(leader.p_m), psi_rad: leader.psi_rad, ..LeaderSample::default() };
        for (f, g) in followers.iter().zip(slots) {
            let e = (follower_target(g, &sample).p - Vector3::from(f.p_m)).norm();
            let sum = sums.entry(f.agent).or_default();
            *sum = (sum.0 + e * e, sum.1 + 1);
        }
    }
    sums.values().map(|(sum, n)| (sum / *n as f64).sqrt()).reduce(f64::max)
}

/// The agent leading each epoch and its first state's time, in epoch order (by epoch, not by
/// arrival: an old leader's last states may arrive after the new one's first).
fn epoch_leaders(seen: &[Seen]) -> Vec<(u32, f64)> {
    let mut by_epoch: BTreeMap<u64, (u32, f64)> = BTreeMap::new();
    for s in seen.iter().filter(|s| s.role == "Leader" && s.mode == "Flying") {
        let first = by_epoch.entry(s.epoch).or_insert((s.agent, s.time_s));
        first.1 = first.1.min(s.time_s);
    }
    by_epoch.into_values().collect()
}

/// How often the leader changed during `seen`: the agent leading each epoch, compared epoch
/// to epoch ([`epoch_leaders`]).
pub fn leader_changes(seen: &[Seen]) -> usize {
    epoch_leaders(seen).windows(2).filter(|w| w[0].0 != w[1].0).count()
}

/// When the leader last changed: the first state of the newest epoch's leader, if that epoch's
/// leader is not the one before it (by epoch, as [`leader_changes`]); `None` without a change.
pub fn last_leader_change_s(seen: &[Seen]) -> Option<f64> {
    epoch_leaders(seen).windows(2).filter(|w| w[0].0 != w[1].0).map(|w| w[1].1).next_back()
}

/// The formation's slots of a path1 mission with `followers` followers, in assignment order.
pub fn path1_slots(followers: usize) -> Vec<Geometry> {
    path1_geometries(followers).into_values().collect()
}

/// The geometry of each follower id of a path1 mission with the scenario's formation: the
/// coordinator gives followers, in id order, the scenario's geometries in order.
pub fn path1_geometries(followers: usize) -> BTreeMap<u32, Geometry> {
    let scenario = sim::Scenario::named("path1").expect("path1");
    scenario
        .followers(followers)
        .into_iter()
        .enumerate()
        .map(|(i, (g, _))| (LEADER + 1 + i as u32, g))
        .collect()
}

/// One mission flown.
#[derive(Debug, Clone)]
pub struct Flight {
    pub mission: u64,
    /// Every state of the mission, as `swarm watch` printed it.
    pub seen: Vec<Seen>,
    /// Every event line of the mission.
    pub events: Vec<String>,
}

/// The coordinator, the agents and `swarm watch` in their namespaces.
pub struct FleetLab {
    pub lab: Lab,
    pub router: String,
    pub prefix: String,
    pub followers: usize,
    pub watch: Lines,
    /// `link-delay`'s control files: `DELAY_MS JITTER_MS` of the leader's link, and of the
    /// operator's link for the commands that [`FleetLab::swarm_delayed`] sends.
    delay_file: std::path::PathBuf,
    ops_delay_file: std::path::PathBuf,
}

impl Drop for FleetLab {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.delay_file);
        let _ = std::fs::remove_file(&self.ops_delay_file);
    }
}

/// Polls `f` every 100 ms until it returns `Some`, for at most `timeout`.
pub fn wait_for<T>(timeout: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out after {timeout:?}: {what}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

impl FleetLab {
    /// A leader and `followers` followers, every agent in the roster and seen by `swarm watch`.
    pub fn new(tag: &str, followers: usize) -> Self {
        let mut hosts = vec!["ops".to_string(), "lead".to_string()];
        hosts.extend((1..=followers).map(|i| format!("f{i}")));
        let names: Vec<&str> = hosts.iter().map(String::as_str).collect();
        let mut lab = Lab::new(&names);
        let router = format!("tcp/{}:7447", netns::HUB_ADDR);
        let prefix = format!("{tag}-{}", std::process::id());
        let quiet = [("RUST_LOG", "warn")];
        lab.spawn(
            "coordinator",
            "hub",
            &binary("coordinator"),
            &strings(&["--prefix", &prefix, "--listen", &router]),
            &quiet,
        );
        let delay_file = std::env::temp_dir().join(format!("swarm-link-delay-{prefix}"));
        let ops_delay_file = std::env::temp_dir().join(format!("swarm-link-delay-ops-{prefix}"));
        let relay = format!("{}:7447", netns::HUB_ADDR);
        for (file, host) in [(&delay_file, "lead"), (&ops_delay_file, "ops")] {
            std::fs::write(file, "0 0").expect("delay control file");
            let control = file.display().to_string();
            lab.spawn(
                &format!("link-delay-{host}"),
                host,
                &binary("link-delay"),
                &strings(&["--listen", "127.0.0.1:7447", "--connect", &relay, "--control", &control]),
                &quiet,
            );
        }
        for (i, host) in hosts.iter().skip(1).enumerate() {
            let id = (LEADER as usize + i).to_string();
            let via = if i == 0 { "tcp/127.0.0.1:7447" } else { router.as_str() };
            lab.spawn(
                host,
                host,
                &binary("agent"),
                &strings(&["--id", &id, "--connect", via, "--prefix", &prefix]),
                &quiet,
            );
        }
        let watch = lab.spawn(
            "watch",
            "ops",
            &binary("swarm"),
            &strings(&["watch", "--connect", &router, "--prefix", &prefix, "--every", "1"]),
            &quiet,
        );
        let fleet = Self { lab, router, prefix, followers, watch, delay_file, ops_delay_file };
        wait_for(Duration::from_secs(40), "every agent in the roster", || {
            let out = fleet.swarm(&["mission", "status"], Duration::from_secs(10));
            let n = String::from_utf8_lossy(&out.stdout)
                .lines()
                .filter(|l| l.trim().starts_with("agent "))
                .count();
            (n == followers + 1).then_some(())
        });
        fleet
    }

    /// Runs `swarm ARGS --connect .. --prefix ..` on `ops`.
    pub fn swarm(&self, args: &[&str], timeout: Duration) -> std::process::Output {
        let mut all = strings(args);
        all.extend(strings(&["--connect", &self.router, "--prefix", &self.prefix]));
        self.lab.run("ops", &binary("swarm"), &all, timeout)
    }

    /// Runs `swarm ARGS` on `ops` through its `link-delay`: what it sends arrives
    /// `delay_ms +- jitter_ms` late (the replies come back at once).
    pub fn swarm_delayed(
        &self,
        args: &[&str],
        delay_ms: f64,
        jitter_ms: f64,
        timeout: Duration,
    ) -> std::process::Output {
        std::fs::write(&self.ops_delay_file, format!("{delay_ms} {jitter_ms}")).expect("delay control file");
        let mut all = strings(args);
        all.extend(strings(&["--connect", "tcp/127.0.0.1:7447", "--prefix", &self.prefix]));
        self.lab.run("ops", &binary("swarm"), &all, timeout)
    }

    /// Delays what the leader sends by `delay_ms +- jitter_ms` (uniform) from now on.
    pub fn leader_delay(&self, delay_ms: f64, jitter_ms: f64) {
        std::fs::write(&self.delay_file, format!("{delay_ms} {jitter_ms}")).expect("delay control file");
    }

    /// Puts `spec` on what `host` sends (netem's words, e.g. `delay 50ms 10ms` or `loss 10%`;
    /// empty: none), with the kernel's netem or `link-netem` ([`super::faults::backend`]).
    pub fn netem(&self, host: &str, spec: &str) {
        if let Err(e) = self.lab.netem_spec(host, spec) {
            panic!("impairing {host} with {spec:?}: {e}");
        }
    }

    /// Starts a path1 mission of `duration_s` with `controller` (agent 1 leading), retrying the
    /// command until it is answered; returns its number.
    pub fn start(&self, controller: &str, duration_s: f64) -> u64 {
        let followers = self.followers.to_string();
        let duration = duration_s.to_string();
        let leader = LEADER.to_string();
        // An agent lost to a bad link in the run before may still be rejoining: a refusal
        // for want of live agents is asked again, for up to 30 s.
        let deadline = Instant::now() + Duration::from_secs(30);
        let out = loop {
            let out = self.swarm(
                &[
                    "mission",
                    "start",
                    "--controller",
                    controller,
                    "--followers",
                    &followers,
                    "--leader",
                    &leader,
                    "--duration-s",
                    &duration,
                    "--timeout-ms",
                    "20000",
                ],
                Duration::from_secs(30),
            );
            if Instant::now() > deadline
                || !String::from_utf8_lossy(&out.stderr).contains("not enough agents")
            {
                break out;
            }
            std::thread::sleep(Duration::from_millis(500));
        };
        let reply = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(out.status.success(), "mission start: {reply}{}", String::from_utf8_lossy(&out.stderr));
        reply
            .split("mission ")
            .nth(1)
            .and_then(|r| r.split(',').next())
            .and_then(|m| m.trim().parse().ok())
            .unwrap_or_else(|| panic!("no mission number in {reply:?}"))
    }

    /// Waits for `mission`'s completion and returns what was seen of it.
    pub fn finish(&self, mission: u64, timeout: Duration) -> Flight {
        let tag = format!("[event] mission {mission} ");
        wait_for(timeout, &format!("mission {mission} completes"), || {
            snapshot(&self.watch)
                .iter()
                .any(|l| l.starts_with(&tag) && l.contains("completed: "))
                .then_some(())
        });
        self.flight(mission)
    }

    /// What was seen of `mission` so far.
    pub fn flight(&self, mission: u64) -> Flight {
        let lines = snapshot(&self.watch);
        let tag = format!("[event] mission {mission} ");
        // States carry no mission number in the watch line: those after the mission's first
        // event belong to it (missions are flown one after another).
        let first = lines.iter().position(|l| l.starts_with(&tag)).unwrap_or(lines.len());
        Flight {
            mission,
            seen: lines[first..].iter().filter_map(|l| parse_state(l)).collect(),
            events: lines[first..].iter().filter(|l| l.starts_with(&tag)).cloned().collect(),
        }
    }

    /// One realtime mission with the leader's link delayed by `delay_ms +- 20 %`: the
    /// after-transient formation RMSE (offline's definition, with roles as flown:
    /// [`formation_rmse_settled`]), and the flight.
    pub fn fly(&self, controller: &str, duration_s: f64, delay_ms: f64) -> (Option<f64>, Flight) {
        self.leader_delay(delay_ms, 0.2 * delay_ms);
        let mission = self.start(controller, duration_s);
        let flight = self.finish(mission, Duration::from_secs_f64(duration_s + 40.0));
        self.leader_delay(0.0, 0.0);
        // Roles as flown: a leader lost to a stalled link re-forms the swarm (its transient left out).
        let rmse = formation_rmse_settled(
            &flight.seen,
            &path1_slots(self.followers),
            sim::metrics::TRANSIENT_S,
            SETTLE_S,
        );
        (rmse, flight)
    }
}

/// The realtime delay tests need root (network namespaces); `None` when they can run.
pub fn unavailable() -> Option<String> {
    netns::unavailable()
}

/// Why loss, duplication and reordering cannot be put on a link here (`None`: they can, with
/// the kernel's netem or, as on this machine, `link-netem`).
pub use super::faults::netem_unavailable;

/// The directory of this crate, for writing sweep results next to the docs.
pub fn docs_figures() -> std::path::PathBuf {
    super::workspace().join("docs").join("figures")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_watch_line_parses() {
        let line = "t   12.340 s  agent   2 Follower Flying  epoch 3 p (  1.000,  -2.500,   1.250) psi  0.524 err 0.010 m decode errors 0";
        let s = parse_state(line).expect("parses");
        assert_eq!((s.time_s, s.agent, s.epoch), (12.34, 2, 3));
        assert_eq!(s.p_m, [1.0, -2.5, 1.25]);
        assert_eq!((s.role.as_str(), s.mode.as_str(), s.psi_rad), ("Follower", "Flying", 0.524));
        assert!(parse_state("[event] mission 1 epoch 1 t 0.000 s: mission Running").is_none());
    }

    #[test]
    fn a_follower_on_its_spot_has_no_error_and_one_off_by_a_metre_has_one() {
        let g = path1_geometries(1);
        let leader = |t: f64| Seen {
            time_s: t,
            agent: LEADER,
            role: "Leader".into(),
            mode: "Flying".into(),
            epoch: 1,
            p_m: [2.0, 0.0, 1.0],
            psi_rad: 0.0,
        };
        let spot =
            follower_target(&g[&2], &LeaderSample { p: Vector3::new(2.0, 0.0, 1.0), ..Default::default() }).p;
        let follower = |t: f64, dx: f64| Seen {
            agent: 2,
            role: "Follower".into(),
            p_m: [spot[0] + dx, spot[1], spot[2]],
            ..leader(t)
        };
        let seen =
            vec![leader(10.0), follower(10.0, 0.0), leader(10.01), follower(10.01, 0.0), follower(9.0, 5.0)];
        assert!(formation_rmse_after(&seen, &g, 10.0).expect("pairs") < 1e-12);
        let off = vec![leader(10.0), follower(10.0, 1.0)];
        assert!((formation_rmse_after(&off, &g, 10.0).expect("pairs") - 1.0).abs() < 1e-12);
        assert_eq!(formation_rmse_after(&[follower(10.0, 0.0)], &g, 10.0), None, "no leader state, no pair");
    }

    #[test]
    fn after_a_leader_change_the_new_roles_are_paired_and_the_re_forming_left_out() {
        let slots = path1_slots(1);
        let at = |agent: u32, role: &str, epoch: u64, t: f64, p: [f64; 3]| Seen {
            time_s: t,
            agent,
            role: role.into(),
            mode: "Flying".into(),
            epoch,
            p_m: p,
            psi_rad: 0.0,
        };
        let spot = |p: [f64; 3]| {
            let s = follower_target(&slots[0], &LeaderSample { p: Vector3::from(p), ..Default::default() }).p;
            [s[0], s[1], s[2]]
        };
        let (l, far) = ([2.0, 0.0, 1.0], [9.0, 9.0, 1.0]);
        let mut seen = vec![at(1, "Leader", 1, 10.0, l), at(2, "Follower", 1, 10.0, spot(l))];
        // Agent 1 is lost at 11 s; agent 2 leads from then on, agent 1 follows: 1 m off while
        // re-forming (left out for SETTLE), then on its spot.
        seen.extend([at(2, "Leader", 2, 11.0, l), at(1, "Follower", 2, 11.0, far)]);
        seen.extend([at(2, "Leader", 2, 12.0, l), at(1, "Follower", 2, 12.0, far)]);
        // The old leader's last state of epoch 1, arrived late: still one change.
        seen.push(at(1, "Leader", 1, 11.5, l));
        seen.extend([at(2, "Leader", 3, 17.0, l), at(1, "Follower", 3, 17.0, spot(l))]);
        assert_eq!(leader_changes(&seen), 1);
        assert_eq!(last_leader_change_s(&seen), Some(11.0), "epoch 3 keeps epoch 2's leader");
        assert_eq!(last_leader_change_s(&seen[..2]), None);
        assert!(formation_rmse_settled(&seen, &slots, 10.0, 5.0).expect("pairs") < 1e-12);
        let unsettled = formation_rmse_settled(&seen, &slots, 10.0, 0.5).expect("pairs");
        assert!(unsettled > 1.0, "the re-forming counted without the settle time: {unsettled}");
        // Fixed roles (agent 1 always the leader) pair the new leader with the old one's states.
        assert!(formation_rmse_after(&seen, &path1_geometries(1), 10.0).expect("pairs") > 1.0);
    }
}
