//! Link impairments without `sch_netem`: iptables hands a host's packets to a `link-netem`
//! process ([`super::impair`] decides each packet's fate) through NFQUEUE.
//!
//! One emulator per host and direction, started at its first use and kept for the lab's life:
//! what a host sends is queued at `mangle POSTROUTING -o eth0` (number 0), what it receives at
//! `mangle PREROUTING -i eth0` (number 1), both in the host's own namespace, with
//! `--queue-bypass` so that packets pass untouched if the emulator is gone. Changing the
//! impairment writes its spec to the emulator's control file and waits for its answer, so a
//! recorded fault time is when the new spec took effect.
//!
//! [`unavailable`] probes (once) for iptables (`iptables-legacy`, which this kernel's
//! `ip_tables` serves) and the kernel's queue.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::{Child, Command};
use std::sync::{Mutex, OnceLock, PoisonError};
use std::time::{Duration, Instant};

use super::netns::{snapshot, Lab, Lines};
use super::{binary, strings};

/// The iptables of this kernel's `ip_tables` (the nft variant needs `nf_tables`).
const IPTABLES: &str = "iptables-legacy";

/// Packets an emulator sent again itself (duplicates), which its rule lets pass.
const MARK: &str = "0x5157";

/// The emulators of one lab, by (host, ingress).
#[derive(Default)]
pub struct Emulators(Mutex<BTreeMap<(String, bool), Emulator>>);

struct Emulator {
    child: Child,
    control: PathBuf,
    lines: Lines,
    /// The spec last written and its answer: the same spec again is no change to answer.
    last: Option<(String, Result<(), String>)>,
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.control);
    }
}

/// Why queue emulation cannot be used here (`None`: it can).
pub fn unavailable() -> Option<String> {
    static WHY: OnceLock<Option<String>> = OnceLock::new();
    WHY.get_or_init(|| {
        if let Some(why) = super::netns::unavailable() {
            return Some(why);
        }
        if !std::path::Path::new("/proc/net/netfilter/nfnetlink_queue").exists() {
            return Some("the kernel has no nfnetlink_queue".into());
        }
        let ns = format!("swl{}-queue-probe", std::process::id());
        let _ = Command::new("ip").args(["netns", "add", &ns]).output();
        let out = Command::new("ip")
            .args(["netns", "exec", &ns, IPTABLES, "-t", "mangle", "-A", "POSTROUTING", "-o", "lo"])
            .args(["-j", "NFQUEUE", "--queue-num", "0", "--queue-bypass"])
            .output();
        let _ = Command::new("ip").args(["netns", "del", &ns]).output();
        match out {
            Ok(o) if o.status.success() => None,
            Ok(o) => Some(format!("{IPTABLES} NFQUEUE fails: {}", String::from_utf8_lossy(&o.stderr).trim())),
            Err(e) => Some(format!("{IPTABLES} not found ({e}); install iptables")),
        }
    })
    .clone()
}

fn iptables(ns: &str, rule: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(["netns", "exec", ns, IPTABLES, "-t", "mangle", "-A"])
        .args(rule)
        .output()
        .map_err(|e| format!("{IPTABLES}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!("{IPTABLES} {} in {ns}: {}", rule.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
    }
}

impl Emulators {
    /// Kills every emulator (their rules die with the namespaces).
    pub fn stop(&self) {
        self.0.lock().unwrap_or_else(PoisonError::into_inner).clear();
    }

    /// Takes the impairments of `host`'s emulators off (those started; none is fine).
    pub fn clear(&self, host: &str) {
        let all = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        let started = all.keys().filter(|(h, _)| h == host).map(|(_, i)| *i).collect::<Vec<_>>();
        drop(all);
        for ingress in started {
            // An emulator that no longer answers passes nothing of its own anyway: the rule's
            // `--queue-bypass` lets packets through once it is gone.
            let _ = self.apply_started(host, ingress, "");
        }
    }

    /// Puts `spec` (tc netem syntax; empty: none) on what `host` sends (`ingress` false) or
    /// receives, starting its emulator on first use; returns once the emulator applied it.
    pub fn apply(&self, lab: &Lab, host: &str, ingress: bool, spec: &str) -> Result<(), String> {
        if let Some(why) = unavailable() {
            return Err(why);
        }
        {
            let mut all = self.0.lock().unwrap_or_else(PoisonError::into_inner);
            let key = (host.to_string(), ingress);
            if let std::collections::btree_map::Entry::Vacant(slot) = all.entry(key) {
                slot.insert(start(lab, host, ingress)?);
            }
        }
        self.apply_started(host, ingress, spec)
    }

    fn apply_started(&self, host: &str, ingress: bool, spec: &str) -> Result<(), String> {
        let mut all = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        let emulator = all.get_mut(&(host.to_string(), ingress)).ok_or("no emulator started")?;
        let spec = spec.trim();
        if let Some((last, answer)) = &emulator.last {
            if last == spec {
                return answer.clone();
            }
        }
        let seen = snapshot(&emulator.lines).len();
        std::fs::write(&emulator.control, spec).map_err(|e| format!("control file: {e}"))?;
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            let lines = snapshot(&emulator.lines);
            if let Some(answer) =
                lines.iter().skip(seen).find(|l| l.starts_with("applied") || l.starts_with("refused"))
            {
                let answer = if answer.starts_with("applied") { Ok(()) } else { Err(answer.clone()) };
                emulator.last = Some((spec.to_string(), answer.clone()));
                return answer;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Err(format!("link-netem on {host} did not answer {spec:?} within 5 s"))
    }
}

fn start(lab: &Lab, host: &str, ingress: bool) -> Result<Emulator, String> {
    let ns = lab.host(host).netns.clone();
    let (queue, hook) = if ingress { ("1", "in") } else { ("0", "out") };
    let control = std::env::temp_dir().join(format!("{ns}-netem-{hook}"));
    std::fs::write(&control, "").map_err(|e| format!("control file: {e}"))?;
    let lines: Lines = Lines::default();
    let args = strings(&["--queue", queue, "--hook", hook, "--control", &control.display().to_string()]);
    let child = lab.start(
        &format!("link-netem {host} {hook}"),
        host,
        &binary("link-netem"),
        &args,
        &[],
        lines.clone(),
    );
    let emulator = Emulator { child, control, lines, last: Some((String::new(), Ok(()))) };
    let deadline = Instant::now() + Duration::from_secs(10);
    while !snapshot(&emulator.lines).iter().any(|l| l.ends_with("ready")) {
        if Instant::now() > deadline {
            return Err(format!("link-netem on {host} did not start"));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let rule = if ingress {
        vec!["PREROUTING", "-i", "eth0", "-j", "NFQUEUE", "--queue-num", queue, "--queue-bypass"]
    } else {
        vec!["POSTROUTING", "-o", "eth0", "-m", "mark", "!", "--mark", MARK]
            .into_iter()
            .chain(["-j", "NFQUEUE", "--queue-num", queue, "--queue-bypass"])
            .collect()
    };
    iptables(&ns, &rule)?;
    Ok(emulator)
}
