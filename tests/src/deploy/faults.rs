//! Faults of a [`Lab`] (issue 12): link impairments with the kernel's network emulation, cut
//! and healed links, and stopped, killed and restarted processes.
//!
//! - [`Lab::impair`] puts a [`Netem`] (delay with jitter, random or Gilbert-Elliott loss,
//!   duplication, reordering, rate limit) on one host's link, in one or both directions;
//!   [`Lab::clear`] takes it off. A later `impair` of the same link replaces the earlier one.
//! - [`Lab::cut`] (in `netns`) and [`Lab::heal`] take a link down and up again.
//! - [`Lab::signal`] stops, continues or kills a lab process; [`Lab::restart`] starts it again
//!   with the same command, its output going on into the same [`Lines`].
//!
//! Every fault is recorded with its wall-clock time ([`wall_us`], the clock the run recorder
//! stamps arrivals with, shared by all namespaces of the machine): [`Lab::faults`].
//!
//! Impairments use the kernel's `netem` qdisc where the kernel has `sch_netem`, and otherwise
//! `link-netem` in user space behind NFQUEUE ([`super::queue_netem`], as on this machine);
//! [`backend`] says which, [`netem_unavailable`] whether either can. A rate limit always uses
//! `tbf`, which kernels without netem often have.

use std::process::Command;
use std::sync::{OnceLock, PoisonError};
use std::time::{SystemTime, UNIX_EPOCH};

use super::netns::{ip, Lab, Lines};

/// Microseconds since the Unix epoch: the time base of [`Fault`]s and recorded arrivals.
pub fn wall_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}

/// What was done, to which host or process.
#[derive(Debug, Clone, PartialEq)]
pub enum FaultKind {
    Cut,
    Heal,
    /// The impairment put on (its `tc` arguments).
    Impair(String),
    Clear,
    Signal(Signal),
    Restart,
}

/// One injected fault.
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// When it took effect ([`wall_us`], taken right after the command returned).
    pub at_us: u64,
    pub kind: FaultKind,
    /// The host (link faults) or process name (process faults).
    pub target: String,
}

/// Signals for process faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// SIGSTOP: the process freezes, its sockets stay open (a hung process).
    Stop,
    /// SIGCONT: a stopped process resumes.
    Cont,
    /// SIGKILL: a crash.
    Kill,
}

impl Signal {
    fn name(self) -> &'static str {
        match self {
            Self::Stop => "STOP",
            Self::Cont => "CONT",
            Self::Kill => "KILL",
        }
    }
}

/// Which way an impairment applies on a host's link (netem shapes what a device sends).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// What the host sends (its `eth0`).
    FromHost,
    /// What the host receives (its link's end on the bridge).
    ToHost,
    /// Both: a delay `d` then adds `2 d` to the round trip.
    Both,
}

/// Packet loss models of netem.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Loss {
    /// Each packet lost independently with this probability (%).
    Random { pct: f64 },
    /// Gilbert-Elliott (netem `gemodel`): `p_pct` good -> bad, `r_pct` bad -> good, a packet is
    /// lost with `bad_loss_pct` in the bad state (netem's 1-h) and `good_loss_pct` in the good
    /// one (1-k): bursts of mean length `100 / r_pct` packets.
    GilbertElliott { p_pct: f64, r_pct: f64, bad_loss_pct: f64, good_loss_pct: f64 },
}

/// One link impairment; the default is none. Percentages are 0..=100, times in ms.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Netem {
    /// Added one-way delay (ms) and its uniform jitter (+- ms).
    pub delay_ms: f64,
    pub jitter_ms: f64,
    pub loss: Option<Loss>,
    pub duplicate_pct: f64,
    /// Packets sent at once, not delayed (netem needs `delay_ms > 0` for it to matter).
    pub reorder_pct: f64,
    /// Rate limit (kbit/s).
    pub rate_kbit: Option<u32>,
}

impl Netem {
    /// A delay with jitter.
    #[must_use]
    pub fn delay(delay_ms: f64, jitter_ms: f64) -> Self {
        Self { delay_ms, jitter_ms, ..Self::default() }
    }

    /// Random loss.
    #[must_use]
    pub fn loss(pct: f64) -> Self {
        Self { loss: Some(Loss::Random { pct }), ..Self::default() }
    }

    /// The qdisc and its parameters, as `tc qdisc replace dev DEV root` takes them: `netem ...`,
    /// or `tbf ...` for a pure rate limit. Panics on a value out of range (a test's mistake).
    #[must_use]
    pub fn tc_args(&self) -> Vec<String> {
        let words = self.netem_words();
        if words.is_empty() {
            if let Some(rate) = self.rate_kbit {
                return tbf(rate);
            }
        }
        let mut args = vec!["netem".to_string()];
        args.extend(words);
        if let Some(rate) = self.rate_kbit {
            args.extend(["rate".into(), format!("{rate}kbit")]);
        }
        args
    }

    /// The impairments besides the rate limit, in netem's words (empty: none).
    fn netem_words(&self) -> Vec<String> {
        let pct = |what: &str, v: f64| {
            assert!((0.0..=100.0).contains(&v), "{what} {v} % is not a percentage");
            format!("{v}%")
        };
        let ms = |what: &str, v: f64| {
            assert!(v.is_finite() && v >= 0.0, "{what} {v} ms");
            format!("{v}ms")
        };
        let mut args = Vec::new();
        if self.delay_ms > 0.0 || self.jitter_ms > 0.0 {
            args.extend(["delay".into(), ms("delay", self.delay_ms), ms("jitter", self.jitter_ms)]);
        }
        match self.loss {
            None => {}
            Some(Loss::Random { pct: p }) => args.extend(["loss".into(), "random".into(), pct("loss", p)]),
            Some(Loss::GilbertElliott { p_pct, r_pct, bad_loss_pct, good_loss_pct }) => args.extend([
                "loss".into(),
                "gemodel".into(),
                pct("p", p_pct),
                pct("r", r_pct),
                pct("1-h", bad_loss_pct),
                pct("1-k", good_loss_pct),
            ]),
        }
        if self.duplicate_pct > 0.0 {
            args.extend(["duplicate".into(), pct("duplicate", self.duplicate_pct)]);
        }
        if self.reorder_pct > 0.0 {
            args.extend(["reorder".into(), pct("reorder", self.reorder_pct)]);
        }
        args
    }
}

/// A rate limit: a burst of two full-size batches, and a queue of at most 100 ms at the rate.
fn tbf(rate_kbit: u32) -> Vec<String> {
    ["tbf", "rate", &format!("{rate_kbit}kbit"), "burst", "16kb", "latency", "100ms"]
        .map(String::from)
        .to_vec()
}

/// The lossy-link TCP profile of [`Lab::tune_tcp_for_loss`] (per network namespace).
pub const LOSSY_LINK_SYSCTLS: [(&str, &str); 2] =
    [("net.ipv4.tcp_rto_min_us", "20000"), ("net.ipv4.tcp_thin_linear_timeouts", "1")];

/// How impairments are put on links here.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Backend {
    /// The kernel's `netem` qdisc.
    Qdisc,
    /// `link-netem` behind NFQUEUE ([`super::queue_netem`]), where the kernel lacks `sch_netem`;
    /// rate limits still use `tbf`.
    Queue,
}

/// How impairments are put on here, or why they cannot be: netem where the kernel has it, else
/// the user-space emulator.
pub fn backend() -> Result<Backend, String> {
    match sch_netem_unavailable() {
        None => Ok(Backend::Qdisc),
        Some(why) => match super::queue_netem::unavailable() {
            None => Ok(Backend::Queue),
            Some(queue) => Err(format!("{why}; and no user-space emulation: {queue}")),
        },
    }
}

/// Why impairments (delay, loss, duplication, reordering) cannot be used here (`None`: they
/// can, through [`backend`]).
pub fn netem_unavailable() -> Option<String> {
    backend().err()
}

/// Why the kernel's netem qdisc cannot be used here (`None`: it can): probed once, by putting
/// a netem qdisc on a veth in a namespace of its own.
pub fn sch_netem_unavailable() -> Option<String> {
    static WHY: OnceLock<Option<String>> = OnceLock::new();
    WHY.get_or_init(|| {
        if let Some(why) = super::netns::unavailable() {
            return Some(why);
        }
        let ns = format!("swl{}-netem-probe", std::process::id());
        let run = |args: &[&str]| Command::new(args[0]).args(&args[1..]).output();
        let _ = run(&["ip", "netns", "add", &ns]);
        let _ = run(&["ip", "-n", &ns, "link", "add", "vx", "type", "veth", "peer", "name", "vy"]);
        let out = run(&["tc", "-n", &ns, "qdisc", "add", "dev", "vx", "root", "netem", "delay", "1ms"]);
        let _ = run(&["ip", "netns", "del", &ns]);
        match out {
            Ok(o) if o.status.success() => None,
            Ok(o) => Some(format!(
                "tc netem fails ({}): the kernel lacks sch_netem",
                String::from_utf8_lossy(&o.stderr).trim()
            )),
            Err(e) => Some(format!("`tc` not found ({e}); install iproute2")),
        }
    })
    .clone()
}

/// Runs `tc ARGS`; `Err` carries its stderr.
fn tc(args: &[&str]) -> Result<(), String> {
    let out = Command::new("tc").args(args).output().map_err(|e| format!("tc: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!("tc {} failed: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
    }
}

impl Lab {
    /// The (namespace, device) pairs whose egress carries `direction` of `host`'s link.
    fn devices(&self, host: &str, direction: Direction) -> Vec<(String, String)> {
        let h = self.host(host);
        let from = (h.netns.clone(), "eth0".to_string());
        let to = (self.hub.netns.clone(), h.hub_end.clone());
        match direction {
            Direction::FromHost => vec![from],
            Direction::ToHost => vec![to],
            Direction::Both => vec![from, to],
        }
    }

    pub(crate) fn record(&self, kind: FaultKind, target: &str) -> u64 {
        let at_us = wall_us();
        self.faults.lock().unwrap_or_else(PoisonError::into_inner).push(Fault {
            at_us,
            kind,
            target: target.to_string(),
        });
        at_us
    }

    /// Every fault so far, in order.
    pub fn faults(&self) -> Vec<Fault> {
        self.faults.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }

    /// Puts `netem` on `host`'s link in `direction` (replacing what was there); returns when it
    /// took effect ([`wall_us`]). `Err` when it cannot be emulated here (see [`backend`]).
    pub fn impair(&self, host: &str, direction: Direction, netem: &Netem) -> Result<u64, String> {
        let args = netem.tc_args();
        let words = netem.netem_words();
        if words.is_empty() || backend()? == Backend::Qdisc {
            for (ns, dev) in self.devices(host, direction) {
                let mut all = vec!["-n", &ns, "qdisc", "replace", "dev", &dev, "root"];
                all.extend(args.iter().map(String::as_str));
                tc(&all)?;
            }
        } else {
            let spec = words.join(" ");
            let ingress = match direction {
                Direction::FromHost => vec![false],
                Direction::ToHost => vec![true],
                Direction::Both => vec![false, true],
            };
            for &i in &ingress {
                self.emulators.apply(self, host, i, &spec)?;
            }
            for (ns, dev) in self.devices(host, direction) {
                match netem.rate_kbit {
                    Some(rate) => {
                        let mut all = vec!["-n", &ns, "qdisc", "replace", "dev", &dev, "root"];
                        let tbf = tbf(rate);
                        all.extend(tbf.iter().map(String::as_str));
                        tc(&all)?;
                    }
                    None => drop(tc(&["-n", &ns, "qdisc", "del", "dev", &dev, "root"])),
                }
            }
        }
        Ok(self.record(FaultKind::Impair(args.join(" ")), host))
    }

    /// Puts `spec` (netem's words, as `tc qdisc ... netem` takes them; empty: none) on what
    /// `host` sends, with the kernel's netem or the user-space emulator ([`backend`]).
    pub fn netem_spec(&self, host: &str, spec: &str) -> Result<(), String> {
        match backend()? {
            Backend::Queue => self.emulators.apply(self, host, false, spec),
            Backend::Qdisc => {
                let ns = &self.host(host).netns;
                let words: Vec<&str> = spec.split_whitespace().collect();
                if words.is_empty() {
                    let _ = tc(&["-n", ns, "qdisc", "del", "dev", "eth0", "root"]);
                    return Ok(());
                }
                let mut args = vec!["-n", ns, "qdisc", "replace", "dev", "eth0", "root", "netem"];
                args.extend(words);
                tc(&args)
            }
        }
    }

    /// Takes every impairment off `host`'s link (both directions; none there is fine).
    pub fn clear(&self, host: &str) -> u64 {
        for (ns, dev) in self.devices(host, Direction::Both) {
            // "No such qdisc" when nothing was put on: the link is clear either way.
            let _ = tc(&["-n", &ns, "qdisc", "del", "dev", &dev, "root"]);
        }
        self.emulators.clear(host);
        self.record(FaultKind::Clear, host)
    }

    /// Sets the kernel's TCP for lossy links in every namespace of the lab (the deployment's
    /// lossy-link profile, `deploy/README.md`): a minimum retransmission timeout of 20 ms (200 ms
    /// by default) and linear, not exponential, backoff while few segments are in flight
    /// (`tcp_thin_linear_timeouts`), so that one lost segment of a 100 Hz state stream costs
    /// tens of milliseconds, not a stall that outlasts the zenoh lease.
    pub fn tune_tcp_for_loss(&self) {
        for ns in std::iter::once(&self.hub.netns).chain(self.hosts.values().map(|h| &h.netns)) {
            for (key, value) in LOSSY_LINK_SYSCTLS {
                let out = Command::new("ip")
                    .args(["netns", "exec", ns, "sysctl", "-qw", &format!("{key}={value}")])
                    .output();
                assert!(
                    out.as_ref().is_ok_and(|o| o.status.success()),
                    "sysctl {key}={value} in {ns}: {out:?}"
                );
            }
        }
    }

    /// Brings `host`'s link up again after [`Lab::cut`]; returns when ([`wall_us`]).
    pub fn heal(&self, host: &str) -> u64 {
        ip(&["-n", &self.hub.netns, "link", "set", &self.host(host).hub_end, "up"]);
        self.record(FaultKind::Heal, host)
    }

    /// The process id of the process started as `name` (its latest start).
    pub fn pid(&mut self, name: &str) -> u32 {
        self.process(name).child.id()
    }

    /// Sends `signal` to the process started as `name`; returns when ([`wall_us`]). After
    /// [`Signal::Kill`] the process is reaped, so [`Lab::restart`] may follow.
    pub fn signal(&mut self, name: &str, signal: Signal) -> u64 {
        let process = self.process(name);
        let pid = process.child.id().to_string();
        let status = Command::new("kill").args([&format!("-{}", signal.name()), &pid]).status();
        assert!(status.is_ok_and(|s| s.success()), "kill -{} {name} ({pid}) failed", signal.name());
        if signal == Signal::Kill {
            let _ = process.child.wait();
        }
        self.record(FaultKind::Signal(signal), name)
    }

    /// Starts the process `name` again with the command it was first started with (killing it
    /// first if it still runs); its output goes on into its [`Lines`]. Returns when it was
    /// started ([`wall_us`]).
    pub fn restart(&mut self, name: &str) -> u64 {
        let process = self.process(name);
        if matches!(process.child.try_wait(), Ok(None)) {
            let _ = process.child.kill();
            let _ = process.child.wait();
        }
        let (host, program, args, env, lines): (String, _, Vec<String>, Vec<(String, String)>, Lines) = (
            process.host.clone(),
            process.program.clone(),
            process.args.clone(),
            process.env.clone(),
            process.lines.clone(),
        );
        let env: Vec<(&str, &str)> = env.iter().map(|(k, v)| (k.as_str(), v.as_str())).collect();
        let child = self.start(name, &host, &program, &args, &env, lines);
        self.process(name).child = child;
        self.record(FaultKind::Restart, name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn netem_arguments_follow_tc_netem_syntax() {
        let every = Netem {
            delay_ms: 20.0,
            jitter_ms: 4.0,
            loss: Some(Loss::GilbertElliott {
                p_pct: 1.0,
                r_pct: 25.0,
                bad_loss_pct: 70.0,
                good_loss_pct: 0.1,
            }),
            duplicate_pct: 1.0,
            reorder_pct: 5.0,
            rate_kbit: Some(1000),
        };
        assert_eq!(
            every.tc_args().join(" "),
            "netem delay 20ms 4ms loss gemodel 1% 25% 70% 0.1% duplicate 1% reorder 5% rate 1000kbit"
        );
        assert_eq!(Netem::loss(10.0).tc_args().join(" "), "netem loss random 10%");
        assert_eq!(Netem::delay(50.0, 10.0).tc_args().join(" "), "netem delay 50ms 10ms");
    }

    #[test]
    fn a_pure_rate_limit_uses_tbf() {
        let rate = Netem { rate_kbit: Some(256), ..Netem::default() };
        assert_eq!(rate.tc_args().join(" "), "tbf rate 256kbit burst 16kb latency 100ms");
        let with_delay = Netem { rate_kbit: Some(256), ..Netem::delay(5.0, 0.0) };
        assert_eq!(with_delay.tc_args()[0], "netem");
    }

    #[test]
    #[should_panic(expected = "not a percentage")]
    fn a_loss_over_100_percent_is_refused() {
        let _ = Netem::loss(120.0).tc_args();
    }
}
