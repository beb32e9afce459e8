//! The `swarm sim` / `swarm reproduce` command line: outputs, and clean refusals.

use std::path::PathBuf;
use std::process::Command;

fn swarm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_swarm"))
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("swarm-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn sim_writes_log_metrics_and_figures() {
    let out = scratch("sim");
    let status = swarm()
        .args([
            "sim",
            "--scenario",
            "path2",
            "--controller",
            "ibs",
            "--circumstance",
            "disturbed",
            "--duration-s",
            "12",
            "--log-hz",
            "50",
            "--out",
        ])
        .arg(&out)
        .status()
        .expect("runs");
    assert!(status.success());
    for f in ["log.csv", "metrics.json", "path3d.svg", "yaw.svg", "distance.svg"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let log = std::fs::read_to_string(out.join("log.csv")).expect("log");
    assert_eq!(log.lines().count(), 1 + 12 * 50, "header + 50 Hz for 12 s");
    assert!(log
        .lines()
        .next()
        .is_some_and(|h| h.starts_with("t_s,v0_x,v0_y,v0_z") && h.ends_with("v1_ref_psi")));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).expect("metrics"))
            .expect("json");
    assert!(m["vehicles"][1]["l2_gain"].as_f64().is_some());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_configuration_exits_2_and_writes_nothing() {
    let dir = scratch("bad");
    std::fs::create_dir_all(&dir).expect("mkdir");
    let cfg = dir.join("run.toml");
    let cases: [(&str, &[&str], &str); 6] = [
        ("scenario = \"path1\"\nfolowers = 2\n", &[], "folowers"),
        ("scenario = \"path7\"\n", &[], "path7"),
        ("[hinf]\ngamma = 0.9\n", &[], "gamma"),
        (
            "[hinf]\ngains = { k_p = 4.0, k_v = [4.0, 3.1, 4.0], k_zeta = 2.0, k_eta = 0.25 }\n",
            &[],
            "K_v on y: 3.1 < 4 required by (17)",
        ),
        ("", &["--dt-s", "NaN"], "dt_s"),
        ("", &["--circumstance", "storm"], "storm"),
    ];
    for (toml, flags, expect) in cases {
        std::fs::write(&cfg, toml).expect("write config");
        let out = dir.join("out");
        let o = swarm()
            .args(["sim", "--config"])
            .arg(&cfg)
            .args(flags)
            .arg("--out")
            .arg(&out)
            .output()
            .expect("runs");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{toml:?} {flags:?}: {stderr}");
        assert!(stderr.contains(expect), "{toml:?}: stderr {stderr:?} lacks {expect:?}");
        assert!(!out.exists(), "{toml:?}: output written");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn reproduce_writes_the_report() {
    let out = scratch("reproduce");
    let o = swarm().args(["reproduce", "--log-hz", "1", "--out"]).arg(&out).output().expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(out.join("REPORT.md")).expect("report");
    assert!(report.contains("## What the numbers say") && report.contains("| path2 disturbed | ibs |"));
    assert!(out.join("eight-mass20-hinf/path3d.svg").is_file());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn mission_reform_without_a_change_is_a_usage_error() {
    let out = swarm()
        .args(["mission", "reform", "--connect", "tcp/127.0.0.1:9", "--prefix", "p", "--mission", "1"])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("give --shape, --geometry or --leader"));
    let both = swarm()
        .args([
            "mission",
            "reform",
            "--connect",
            "tcp/127.0.0.1:9",
            "--prefix",
            "p",
            "--mission",
            "1",
            "--shape",
            "v",
            "--geometry",
            "2,0,0",
        ])
        .output()
        .expect("runs");
    assert_eq!(both.status.code(), Some(2), "--shape and --geometry conflict");
}

#[test]
fn demo_says_when_the_dashboard_address_is_taken_before_starting_anything() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = taken.local_addr().expect("address");
    let out = swarm().args(["demo", "--web-listen", &addr.to_string()]).output().expect("runs");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&format!("{addr} is not free")) && stderr.contains("--web-listen"), "{stderr}");
    assert!(!String::from_utf8_lossy(&out.stdout).contains("started"), "nothing may start");
}

#[test]
fn campaign_writes_its_files_and_refuses_bad_files_with_exit_2() {
    let dir = scratch("campaign");
    std::fs::create_dir_all(&dir).expect("mkdir");
    let cfg = dir.join("small.toml");
    std::fs::write(
        &cfg,
        "controllers = [\"hinf\", \"ibs\"]\n[mission]\nscenario = \"path1\"\nduration_s = \
            12.0\ndt_s = 0.002\n[params]\nmass_factor = { uniform = [0.9, 1.1] }\n",
    )
    .expect("write");
    let out = dir.join("out");
    let o = swarm()
        .args(["campaign", "--samples", "3", "--seed", "5", "--threads", "2", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(stderr.contains("3/3 samples") && stderr.contains("ETA"), "progress: {stderr}");
    let csv = std::fs::read_to_string(out.join("samples.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 4, "{csv}");
    let md = std::fs::read_to_string(out.join("CAMPAIGN.md")).expect("md");
    assert!(md.contains("3 sampled worlds") && md.contains("seed = 5"), "{md}");
    for f in ["cdf.svg", "sensitivity.svg", "vs_mass_factor.svg"] {
        assert!(std::fs::read_to_string(out.join(f)).expect(f).starts_with("<svg"), "{f}");
    }
    for (toml, expect) in [
        ("[params]\nmass_factor = { uniform = [0.1, 1.0] }\n", "outside the allowed"),
        ("samles = 3\n", "samles"),
    ] {
        std::fs::write(&cfg, toml).expect("write");
        let bad_out = dir.join("bad");
        let o = swarm()
            .args(["campaign", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&bad_out)
            .output()
            .expect("runs");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{toml}: {stderr}");
        assert!(stderr.contains(expect), "{stderr}");
        assert!(!bad_out.exists());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
