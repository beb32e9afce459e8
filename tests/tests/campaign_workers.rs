//! `swarm campaign --connect` over two `swarm worker`s on loopback, one killed mid-campaign:
//! its range is queued again, and the merged files equal a local run's byte for byte; and a
//! campaign farmed through the secure router (mTLS, access control) equals a local run too.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::Duration;

use std::path::Path;

use integration_tests::secure::secure_router;
use integration_tests::{bin, block_on, free_port, serial, unique_prefix, Proc, TempDir};

/// A child killed on drop whose stderr lines arrive on a channel.
struct Watched {
    child: Child,
    lines: Receiver<String>,
}

impl Watched {
    fn spawn(args: &[String]) -> Self {
        let mut child = Command::new(bin("swarm"))
            .args(args)
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("swarm starts");
        let (tx, lines) = channel();
        let stderr = child.stderr.take().expect("piped");
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Self { child, lines }
    }

    /// Waits (at most 60 s) for a stderr line containing `what`.
    fn wait_for(&self, what: &str) -> String {
        loop {
            match self.lines.recv_timeout(Duration::from_secs(60)) {
                Ok(line) if line.contains(what) => return line,
                Ok(_) => {}
                Err(e) => panic!("no stderr line with {what:?}: {e}"),
            }
        }
    }
}

impl Drop for Watched {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[test]
fn a_killed_workers_range_is_flown_again_and_the_result_equals_a_local_run() {
    let _serial = serial();
    let dir = TempDir::new("campaign-workers");
    let cfg = dir.0.join("c.toml");
    std::fs::write(
        &cfg,
        "samples = 40\nseed = 9\ncontrollers = [\"hinf\", \"ibs\"]\n[mission]\nscenario = \
            \"path1\"\nduration_s = 30.0\n[params]\nmass_factor = \
            { uniform = [0.8, 1.2] }\npulse_x_force_n = { uniform = [-2.0, 2.0] }\npulse_x_start_s \
            = { uniform = [11.0, 20.0] }\ndelay_steps = { choice = [0, 10, 20] }\n",
    )
    .expect("write");
    let arg = |s: &str| s.to_string();
    let path = |p: &std::path::Path| p.display().to_string();
    let local = dir.0.join("local");
    let status = Command::new(bin("swarm"))
        .args([
            arg("campaign"),
            arg("--config"),
            path(&cfg),
            arg("--threads"),
            arg("1"),
            arg("--out"),
            path(&local),
        ])
        .stderr(Stdio::null())
        .status()
        .expect("local run");
    assert!(status.success());

    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let prefix = unique_prefix("campaign");
    let _router =
        Proc::spawn("coordinator", &[arg("--prefix"), prefix.to_string(), arg("--listen"), endpoint.clone()]);
    let worker = |id: u32| {
        Watched::spawn(&[
            arg("worker"),
            arg("--connect"),
            endpoint.clone(),
            arg("--prefix"),
            prefix.to_string(),
            arg("--id"),
            id.to_string(),
            arg("--threads"),
            arg("1"),
        ])
    };
    let mut doomed = worker(1);
    let survivor = worker(2);
    doomed.wait_for("ready");
    survivor.wait_for("ready");
    let farmed = dir.0.join("farmed");
    let mut farmer = Watched::spawn(&[
        arg("campaign"),
        arg("--config"),
        path(&cfg),
        arg("--connect"),
        endpoint.clone(),
        arg("--prefix"),
        prefix.to_string(),
        arg("--task-samples"),
        arg("2"),
        arg("--out"),
        path(&farmed),
    ]);
    // Worker 1 has served a range and taken its next: kill it in the middle of that one.
    doomed.wait_for("served samples");
    let _ = doomed.child.kill();
    let _ = doomed.child.wait();
    assert!(farmer.child.try_wait().expect("farmer status").is_none(), "the campaign was still running");
    let status = farmer.child.wait().expect("farmer ends");
    assert!(status.success(), "farmed campaign failed");
    let served: Vec<String> = survivor.lines.try_iter().filter(|l| l.contains("served samples")).collect();
    assert!(!served.is_empty(), "the survivor served ranges");
    for file in ["samples.csv", "samples.arrow", "cdf.svg", "sensitivity.svg", "vs_mass_factor.svg"] {
        let a = std::fs::read(local.join(file)).expect("local file");
        let b = std::fs::read(farmed.join(file)).expect("farmed file");
        assert!(a == b, "{file} differs between the local and the farmed run");
    }
    let csv = std::fs::read_to_string(farmed.join("samples.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 41);
}

/// A farmed campaign through the secure router: `swarm worker` with worker-1's certificate
/// serves, `swarm campaign --connect` with the operator's farms, and the merged result equals
/// a local run's byte for byte (what the loopback farm test checks without TLS or ACL).
#[test]
fn a_campaign_farmed_through_the_secure_router_equals_a_local_run() {
    let _serial = serial();
    block_on(async {
        let (certs, prefix, _router, endpoint) = secure_router("acl-farm").await;
        let cfg = certs.0.join("c.toml");
        let toml =
            "samples = 6\nseed = 4\ncontrollers = [\"hinf\", \"ibs\"]\n[mission]\nscenario = \"path1\"\n\
                    duration_s = 12.0\n[params]\nmass_factor = { uniform = [0.8, 1.2] }\n";
        std::fs::write(&cfg, toml).expect("campaign config");
        let s = |p: &Path| p.to_string_lossy().into_owned();
        let campaign =
            |out: &Path| ["campaign", "--config", &s(&cfg), "--out", &s(out)].map(String::from).to_vec();
        let local = certs.0.join("local");
        let status = Command::new(bin("swarm")).args(campaign(&local)).status().expect("local campaign");
        assert!(status.success(), "local campaign");

        let config = |name: &str| certs.0.join(format!("{name}.host.json5"));
        let worker_args =
            ["worker", "--connect", &endpoint, "--prefix", prefix.as_str(), "--id", "1", "--threads", "1"];
        let worker1 = config("worker-1");
        let _worker = Proc::spawn_with_env(
            "swarm",
            &worker_args.map(String::from),
            &[("ZENOH_CONFIG", worker1.as_os_str())],
        );
        let farmed = certs.0.join("farmed");
        let mut farm = campaign(&farmed);
        farm.extend(
            ["--connect", &endpoint, "--prefix", prefix.as_str(), "--task-samples", "2"].map(String::from),
        );
        let status = Command::new(bin("swarm"))
            .args(farm)
            .env("ZENOH_CONFIG", config("operator"))
            .status()
            .expect("farmed campaign");
        assert!(status.success(), "farmed campaign through the secure router");
        for file in ["samples.csv", "samples.arrow", "cdf.svg"] {
            let read = |dir: &Path| std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
            assert!(read(&local) == read(&farmed), "{file} differs between the local and the farmed run");
        }
    });
}
