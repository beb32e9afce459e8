//! Network namespaces as hosts, for the multi-host deployment test (`tests/tests/deploy_netns.rs`).
//!
//! A [`Lab`] is a star of namespaces: one hub namespace holds a bridge (the network's switch)
//! with the address `10.77.0.1/24`, and every host namespace is joined to it by its own veth
//! link (`eth0` in the host, `v<n>` on the bridge). Processes run inside a host with
//! `ip netns exec`; [`Lab::cut`] takes a host's link down as a pulled cable would. The other
//! faults (netem impairments, heal, signals, restarts) are in [`super::faults`].
//!
//! The addresses live only inside the lab's namespaces, so concurrent labs never clash;
//! namespace names carry the test's pid and a counter. Dropping the lab kills its processes
//! and deletes its namespaces (which removes the veths and the bridge), also when the test
//! panicked.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::net::Ipv4Addr;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

/// The hub's address on the lab network; hosts get `10.77.0.2` onwards.
pub const HUB_ADDR: Ipv4Addr = Ipv4Addr::new(10, 77, 0, 1);

/// Why the lab cannot be built here: the test skips (fails under CI, see `skip`).
pub fn unavailable() -> Option<String> {
    let uid = Command::new("id")
        .arg("-u")
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string());
    if uid.as_deref() != Some("0") {
        return Some("not root (network namespaces need CAP_SYS_ADMIN)".into());
    }
    match Command::new("ip").args(["netns", "list"]).stdout(Stdio::null()).stderr(Stdio::null()).status() {
        Ok(s) if s.success() => None,
        Ok(s) => Some(format!("`ip netns list` failed ({s})")),
        Err(e) => Some(format!("`ip` not found ({e}); install iproute2")),
    }
}

/// Runs `ip ARGS`, panicking with its stderr on failure.
pub(crate) fn ip(args: &[&str]) {
    let out = Command::new("ip").args(args).output().unwrap_or_else(|e| panic!("ip {}: {e}", args.join(" ")));
    assert!(out.status.success(), "ip {} failed: {}", args.join(" "), String::from_utf8_lossy(&out.stderr));
}

/// One host of the lab.
#[derive(Debug, Clone)]
pub struct Host {
    /// The namespace's name.
    pub netns: String,
    /// Its address on the lab network.
    pub addr: Ipv4Addr,
    /// Its link's end on the bridge, in the hub namespace.
    pub(crate) hub_end: String,
}

/// A process of the lab and how it was started, so that it can be started again
/// ([`Lab::restart`](super::faults)) with its output going on into the same [`Lines`].
pub(crate) struct LabProcess {
    pub(crate) name: String,
    pub(crate) host: String,
    pub(crate) program: std::path::PathBuf,
    pub(crate) args: Vec<String>,
    pub(crate) env: Vec<(String, String)>,
    pub(crate) lines: Lines,
    pub(crate) child: Child,
}

/// Output lines of a lab process (stdout), shared with the thread that reads them.
pub type Lines = Arc<Mutex<Vec<String>>>;

/// A copy of the lines so far.
pub fn snapshot(lines: &Lines) -> Vec<String> {
    lines.lock().unwrap_or_else(PoisonError::into_inner).clone()
}

/// The namespaces, links and processes of one test.
pub struct Lab {
    pub hub: Host,
    pub hosts: BTreeMap<String, Host>,
    namespaces: Vec<String>,
    pub(crate) children: Vec<LabProcess>,
    /// Every fault injected, in order (see [`super::faults::Fault`]).
    pub(crate) faults: Mutex<Vec<super::faults::Fault>>,
    /// The user-space impairments of the lab's links, where the kernel has no netem.
    pub(crate) emulators: super::queue_netem::Emulators,
}

impl Lab {
    /// A hub and one host per name, each linked to the hub's bridge and up.
    pub fn new(hosts: &[&str]) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let run = format!("swl{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed));
        let hub = Host { netns: format!("{run}-hub"), addr: HUB_ADDR, hub_end: String::new() };
        let mut lab = Self {
            hub: hub.clone(),
            hosts: BTreeMap::new(),
            namespaces: Vec::new(),
            children: Vec::new(),
            faults: Mutex::default(),
            emulators: super::queue_netem::Emulators::default(),
        };
        ip(&["netns", "add", &hub.netns]);
        lab.namespaces.push(hub.netns.clone());
        ip(&["-n", &hub.netns, "link", "set", "lo", "up"]);
        ip(&["-n", &hub.netns, "link", "add", "br0", "type", "bridge"]);
        ip(&["-n", &hub.netns, "addr", "add", &format!("{HUB_ADDR}/24"), "dev", "br0"]);
        ip(&["-n", &hub.netns, "link", "set", "br0", "up"]);
        for (i, name) in hosts.iter().enumerate() {
            let n = u8::try_from(i + 2).expect("fewer than 250 hosts");
            let host = Host {
                netns: format!("{run}-{name}"),
                addr: Ipv4Addr::new(10, 77, 0, n),
                hub_end: format!("v{n}"),
            };
            ip(&["netns", "add", &host.netns]);
            lab.namespaces.push(host.netns.clone());
            ip(&["-n", &host.netns, "link", "set", "lo", "up"]);
            // Both ends are created inside their namespaces: no interface name in the root one.
            ip(&[
                "-n",
                &hub.netns,
                "link",
                "add",
                &host.hub_end,
                "type",
                "veth",
                "peer",
                "name",
                "eth0",
                "netns",
                &host.netns,
            ]);
            ip(&["-n", &hub.netns, "link", "set", &host.hub_end, "master", "br0"]);
            ip(&["-n", &hub.netns, "link", "set", &host.hub_end, "up"]);
            ip(&["-n", &host.netns, "addr", "add", &format!("{}/24", host.addr), "dev", "eth0"]);
            ip(&["-n", &host.netns, "link", "set", "eth0", "up"]);
            lab.hosts.insert((*name).to_string(), host);
        }
        lab
    }

    /// The host called `name` (the hub is `hub`).
    pub fn host(&self, name: &str) -> &Host {
        if name == "hub" {
            return &self.hub;
        }
        self.hosts.get(name).unwrap_or_else(|| panic!("no host {name}"))
    }

    fn command(&self, host: &str, program: &Path, args: &[String], env: &[(&str, &str)]) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.host(host).netns]).arg(program).args(args).stdin(Stdio::null());
        for (k, v) in env {
            c.env(k, v);
        }
        c
    }

    /// Starts `program` inside `host` (`ip netns exec` execs it, so the child is the program);
    /// its stdout lines are collected, its stderr goes to the test's stderr.
    pub fn spawn(
        &mut self,
        name: &str,
        host: &str,
        program: &Path,
        args: &[String],
        env: &[(&str, &str)],
    ) -> Lines {
        let lines: Lines = Arc::default();
        let process = LabProcess {
            name: name.to_string(),
            host: host.to_string(),
            program: program.to_path_buf(),
            args: args.to_vec(),
            env: env.iter().map(|(k, v)| ((*k).to_string(), (*v).to_string())).collect(),
            child: self.start(name, host, program, args, env, lines.clone()),
            lines: lines.clone(),
        };
        self.children.push(process);
        lines
    }

    /// Starts one process whose stdout lines go to `sink`.
    pub(crate) fn start(
        &self,
        name: &str,
        host: &str,
        program: &Path,
        args: &[String],
        env: &[(&str, &str)],
        sink: Lines,
    ) -> Child {
        let mut child = self
            .command(host, program, args, env)
            .stdout(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("starting {name} ({}): {e}", program.display()));
        let stdout = child.stdout.take().expect("piped stdout");
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                sink.lock().unwrap_or_else(PoisonError::into_inner).push(line);
            }
        });
        child
    }

    /// The process started as `name`.
    pub(crate) fn process(&mut self, name: &str) -> &mut LabProcess {
        self.children.iter_mut().find(|p| p.name == name).unwrap_or_else(|| panic!("no process {name}"))
    }

    /// Runs `program` inside `host` to completion, killed after `timeout`.
    pub fn run(&self, host: &str, program: &Path, args: &[String], timeout: Duration) -> Output {
        let mut all = vec![
            "-k".to_string(),
            "2".into(),
            format!("{}", timeout.as_secs_f64()),
            program.display().to_string(),
        ];
        all.extend_from_slice(args);
        self.command(host, Path::new("timeout"), &all, &[])
            .output()
            .unwrap_or_else(|e| panic!("running {}: {e}", program.display()))
    }

    /// Takes `host`'s link down at the bridge: the host is cut off, its processes keep running.
    /// [`Lab::heal`](super::faults) brings it back.
    pub fn cut(&self, host: &str) {
        ip(&["-n", &self.hub.netns, "link", "set", &self.host(host).hub_end, "down"]);
        self.record(super::faults::FaultKind::Cut, host);
    }

    /// Sends SIGTERM to the process started as `name` and waits up to `timeout` for its exit.
    pub fn terminate(&mut self, name: &str, timeout: Duration) -> Option<ExitStatus> {
        let child = &mut self.process(name).child;
        let _ = Command::new("kill").args(["-TERM", &child.id().to_string()]).status();
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Ok(Some(status)) = child.try_wait() {
                return Some(status);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        self.emulators.stop();
        for p in &mut self.children {
            // SIGKILL, which also ends a process left stopped by a fault.
            let _ = p.child.kill();
            let _ = p.child.wait();
        }
        // Deleting a namespace destroys its interfaces, and a veth dies with either end.
        for ns in self.namespaces.iter().rev() {
            let _ = Command::new("ip").args(["netns", "del", ns]).stderr(Stdio::null()).status();
        }
    }
}
