//! Issue 14: a mission recorded by `swarm record` reads back with an independent reader (the
//! PyPI `mcap` package, `recording/python/check_mcap.py`), replays byte for byte into a fresh
//! prefix, and the offline runner's MCAP equals its CSV.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use integration_tests::{
    bin, block_on, last_published_step, serial, spec, unique_prefix, within, Probe, Swarm, TempDir,
};
use recording::mcap::McapReader;
use serde_json::Value;
use wire::{ClockMode, Lifecycle, Mode};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Runs `swarm args..` to its end (at most `limit`).
async fn swarm(args: Vec<String>, limit: Duration) -> ExitStatus {
    let mut child = tokio::process::Command::new(bin("swarm"))
        .args(&args)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .expect("swarm starts");
    within(limit, &format!("swarm {}", args.join(" ")), child.wait()).await.expect("swarm exits")
}

/// Waits until the router knows a subscriber of `key` other than the agents' and the
/// coordinator's (only `swarm record` subscribes to all of `swarm/{prefix}/**`).
async fn until_subscribed(probe: &Probe, key: String) {
    let publisher = probe.session.declare_publisher(key).await.expect("publisher");
    within(Duration::from_secs(15), "the recorder subscribes", async {
        while !publisher.matching_status().await.is_ok_and(|s| s.matching()) {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await;
}

/// Every raw state payload of a file, per agent, in file order.
fn raw_states(file: &Path) -> BTreeMap<u32, Vec<Vec<u8>>> {
    let reader = McapReader::new(std::fs::File::open(file).expect("open")).expect("mcap");
    let mut out: BTreeMap<u32, Vec<Vec<u8>>> = BTreeMap::new();
    for m in reader {
        let m = m.expect("message");
        if let Ok(wire::Key::State { agent, .. }) = m.channel.topic.parse::<wire::Key>() {
            out.entry(agent.get()).or_default().push(m.data);
        }
    }
    out
}

fn check_channels(report: &Value) {
    let channels = report["channels"].as_array().expect("channels");
    let topics: Vec<&str> = channels.iter().filter_map(|c| c["topic"].as_str()).collect();
    let raw = format!("x-swarm-wire-v{}", wire::SCHEMA_VERSION);
    for c in channels {
        let topic = c["topic"].as_str().unwrap_or_default();
        assert!(
            c["schema"].is_string() && c["schema_bytes"].as_u64() > Some(0),
            "{topic} has its schema: {c}"
        );
        assert_eq!(c["log_monotonic"], true, "{topic}: log times never go backwards");
        let encoding = if topic.starts_with("swarm/") { raw.as_str() } else { "json" };
        assert_eq!(c["message_encoding"], encoding, "{topic}");
        let per_agent = topic.ends_with("/state") || topic.ends_with("/telemetry");
        if per_agent {
            assert_eq!(c["publish_monotonic"], true, "{topic}: mission times never go backwards");
        }
    }
    for want in ["/tf", "/scene/vehicles", "/scene/targets", "/scene/reference", "/events"] {
        assert!(topics.contains(&want), "{want} in {topics:?}");
    }
    for id in 1..=4 {
        for want in
            [format!("/agent/{id}/telemetry"), format!("agent/{id}/state"), format!("agent/{id}/assignment")]
        {
            assert!(topics.iter().any(|t| t.ends_with(&want)), "{want} in {topics:?}");
        }
    }
    assert!(topics.iter().any(|t| t.ends_with("/clock")) && topics.iter().any(|t| t.ends_with("/ack")));
}

#[test]
fn a_recorded_lockstep_mission_reads_back_in_python_and_replays_byte_for_byte() {
    let Some(python) = integration_tests::python_with("mcap") else {
        integration_tests::skip("needs the PyPI package mcap (pip install mcap)");
        return;
    };
    let _serial = serial();
    let dir = TempDir::new("recording");
    let file = dir.0.join("mission.mcap");
    block_on(async {
        let swarm_ = Swarm::start("rec", 4);
        let probe = Probe::connect(&swarm_).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        let record = tokio::spawn(swarm(
            [
                "record",
                "--connect",
                &swarm_.endpoint,
                "--prefix",
                swarm_.prefix.as_str(),
                "--out",
                &file.to_string_lossy(),
                "--mission",
                "next",
                // Lockstep: once the mission completes nothing of it is in flight (record.rs).
                "--linger-ms",
                "0",
            ]
            .map(String::from)
            .to_vec(),
            Duration::from_secs(120),
        ));
        until_subscribed(&probe, format!("swarm/{}/recorder-probe", swarm_.prefix)).await;
        let (duration_s, every) = (3.0, 10);
        let mission = probe.start(spec(3, ClockMode::Lockstep, duration_s, every)).await;
        probe.wait_lifecycle(mission, Lifecycle::Completed, Duration::from_secs(60)).await;
        probe.until_published(mission, &[1, 2, 3, 4], last_published_step(duration_s, every)).await;
        let status = record.await.expect("join");
        assert!(status.success(), "swarm record stopped at the end of the mission: {status}");

        let out = Command::new(&python)
            .arg(root().join("recording/python/check_mcap.py"))
            .arg(&file)
            .output()
            .expect("python runs");
        assert!(out.status.success(), "check_mcap.py: {}", String::from_utf8_lossy(&out.stderr));
        let report: Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
        check_channels(&report);
        // The Start and its reply, from the coordinator's journal (queries are point to point).
        let journal_key = wire::Key::journal(&swarm_.prefix).to_string();
        let journal: Vec<wire::CommandJournal> = McapReader::new(std::fs::File::open(&file).expect("open"))
            .expect("mcap")
            .map(|m| m.expect("message"))
            .filter(|m| m.channel.topic == journal_key)
            .map(|m| wire::decode(&m.data).expect("a CommandJournal"))
            .collect();
        assert!(
            journal.iter().any(|j| matches!(j.request, Some(wire::MissionRequest::Start(_)))
                && matches!(j.reply, wire::MissionReply::Accepted { mission: m, .. } if m == mission)),
            "the recording holds the Start and its reply: {journal:?}"
        );
        let flown: Vec<(u32, u64, u64)> = probe
            .states()
            .iter()
            .filter(|(_, s)| s.mission == mission && s.mode == Mode::Flying)
            .map(|(_, s)| (s.agent.get(), s.seq, s.step))
            .collect();
        for id in 1..=4u32 {
            let raw = report["raw_states"][id.to_string()].as_array().expect("raw states");
            let recorded: Vec<(u32, u64, u64)> = raw
                .iter()
                .filter(|r| r[4] == Mode::Flying as u8)
                .map(|r| (id, r[0].as_u64().unwrap_or(0), r[1].as_u64().unwrap_or(0)))
                .collect();
            let published: Vec<_> = flown.iter().filter(|f| f.0 == id).copied().collect();
            assert_eq!(recorded, published, "agent {id}: the recording holds every state flown, in order");
            let positions: HashMap<u64, Vec<&Value>> = raw.iter().fold(HashMap::new(), |mut m, r| {
                m.entry(r[2].as_u64().unwrap_or(0)).or_default().push(&r[3]);
                m
            });
            for (topic, decoded, every) in [("tf", &report["tf"], 5), ("telemetry", &report["telemetry"], 10)]
            {
                let decoded = decoded[id.to_string()].as_array().expect("decoded");
                assert!(
                    decoded.len() * every >= published.len(),
                    "agent {id}: {topic}, one in {every} of 100 Hz"
                );
                for d in decoded {
                    let at = d[0].as_u64().unwrap_or(0);
                    // Decoded positions are the raw ones rounded to 1 um (recording::foxglove).
                    let near = |p: &&Value| {
                        (0..3).all(|i| {
                            (p[i].as_f64().unwrap_or(f64::NAN) - d[1][i].as_f64().unwrap_or(0.0)).abs()
                                <= 5.1e-7
                        })
                    };
                    assert!(
                        positions.get(&at).is_some_and(|ps| ps.iter().any(near)),
                        "agent {id}: {topic} at {at} ns {} is no raw state's position",
                        d[1]
                    );
                }
            }
        }

        // Replay into a fresh prefix: the same payloads, per agent, in order.
        let fresh = unique_prefix("replay");
        let received: Arc<Mutex<BTreeMap<u32, Vec<Vec<u8>>>>> = Arc::default();
        let sink = received.clone();
        let _subscriber = probe
            .session
            .declare_subscriber(format!("swarm/{fresh}/agent/*/state"))
            .callback(move |sample| {
                if let Ok(wire::Key::State { agent, .. }) = sample.key_expr().as_str().parse::<wire::Key>() {
                    let mut all = sink.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                    all.entry(agent.get()).or_default().push(sample.payload().to_bytes().into_owned());
                }
            })
            .await
            .expect("subscribe");
        let started = Instant::now();
        let status = swarm(
            vec![
                "replay".into(),
                file.to_string_lossy().into_owned(),
                "--connect".into(),
                swarm_.endpoint.clone(),
                "--prefix".into(),
                fresh.to_string(),
                "--speed".into(),
                "100".into(),
            ],
            Duration::from_secs(60),
        )
        .await;
        assert!(status.success(), "swarm replay: {status}");
        let recorded = raw_states(&file);
        let total: usize = recorded.values().map(Vec::len).sum();
        let deadline = Instant::now() + Duration::from_secs(10);
        while received.lock().map(|r| r.values().map(Vec::len).sum::<usize>()).unwrap_or(0) < total
            && Instant::now() < deadline
        {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        let got = received.lock().map(|r| r.clone()).unwrap_or_default();
        assert_eq!(got.keys().collect::<Vec<_>>(), recorded.keys().collect::<Vec<_>>());
        for (id, want) in &recorded {
            // Where the first difference is says whether states were lost (and which) or changed.
            let first = got[id].iter().zip(want).position(|(g, w)| g != w);
            assert!(
                got[id] == *want,
                "agent {id}: {} replayed, {} recorded; first difference at {first:?}",
                got[id].len(),
                want.len()
            );
        }
        println!("{total} states replayed at 100x in {:?}", started.elapsed());
    });
}

/// The CSV columns of a `swarm sim` log by name.
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).expect("log.csv");
    let mut lines = text.lines();
    let header = lines.next().expect("header").split(',').map(String::from).collect();
    let rows = lines.map(|l| l.split(',').map(|x| x.parse().expect("a number")).collect()).collect();
    (header, rows)
}

/// The text of `key`'s value in a flat JSON object, or in an object of numbers.
fn raw<'a>(json: &'a str, key: &str) -> &'a str {
    let pattern = format!("\"{key}\":");
    let start = json.find(&pattern).unwrap_or_else(|| panic!("{key} in {json}")) + pattern.len();
    let rest = &json[start..];
    let end = if rest.starts_with('{') { rest.find('}').map(|e| e + 1) } else { rest.find([',', '}']) };
    &rest[..end.unwrap_or(rest.len())]
}

fn num(text: &str) -> f64 {
    text.parse().unwrap_or_else(|e| panic!("{text:?}: {e}"))
}

fn xyz(object: &str, keys: [&str; 3]) -> [f64; 3] {
    keys.map(|k| num(raw(object, k)))
}

#[test]
fn the_offline_mcap_of_path1_equals_its_csv() {
    let dir = TempDir::new("offline-mcap");
    let file = dir.0.join("path1.mcap");
    block_on(async {
        let args = ["sim", "--scenario", "path1", "--followers", "2", "--duration-s", "3", "--log-hz", "50"];
        let mut args: Vec<String> = args.map(String::from).to_vec();
        args.extend(["--out".into(), dir.0.join("run").to_string_lossy().into_owned()]);
        args.extend(["--mcap".into(), file.to_string_lossy().into_owned()]);
        assert!(swarm(args, Duration::from_secs(60)).await.success());
    });
    let (header, rows) = csv(&dir.0.join("run/log.csv"));
    let column =
        |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("column {name}"));
    // Compared as text parsed by `str::parse` (exact; serde_json's float parsing may be an ulp off)
    // with the CSV's full-precision values rounded as the decoded channels round them
    // (`recording::foxglove`: to 1e-6, `round(x 1e6) / 1e6`).
    let micro = |x: f64| (x * 1e6).round() / 1e6;
    let mut telemetry: BTreeMap<u32, Vec<String>> = BTreeMap::new();
    let mut transforms: BTreeMap<u32, Vec<String>> = BTreeMap::new();
    for m in McapReader::new(std::fs::File::open(&file).expect("open")).expect("mcap") {
        let m = m.expect("message");
        let text = String::from_utf8(m.data).expect("utf-8");
        if m.channel.topic.ends_with("/telemetry") {
            telemetry.entry(raw(&text, "agent").parse().expect("id")).or_default().push(text);
        } else if m.channel.topic == "/tf" {
            let frame = raw(&text, "child_frame_id").trim_matches('"').trim_start_matches("agent-");
            transforms.entry(frame.parse().expect("id")).or_default().push(text);
        }
    }
    assert_eq!(telemetry.keys().copied().collect::<Vec<_>>(), [1, 2, 3], "leader 1, followers 2 and 3");
    for (vehicle, (id, messages)) in telemetry.iter().enumerate() {
        assert_eq!(messages.len(), rows.len(), "agent {id}: one message per CSV row");
        assert_eq!(transforms[id].len(), rows.len());
        for ((row, m), tf) in rows.iter().zip(messages).zip(&transforms[id]) {
            let at = |f: &str| row[column(&format!("v{vehicle}_{f}"))];
            let t = row[column("t_s")];
            assert_eq!(num(raw(m, "time_s")), micro(t));
            let p = [at("x"), at("y"), at("z")].map(micro);
            assert_eq!(xyz(raw(m, "position_m"), ["x", "y", "z"]), p, "agent {id} at {t} s");
            assert_eq!(xyz(raw(tf, "translation"), ["x", "y", "z"]), p, "agent {id} at {t} s");
            let angles = xyz(raw(m, "attitude_rad"), ["roll", "pitch", "yaw"]);
            assert_eq!(angles, [at("phi"), at("theta"), at("psi")].map(micro), "agent {id} at {t} s");
            assert_eq!(num(raw(m, "thrust_n")), micro(at("thrust_n")), "agent {id} at {t} s");
        }
    }
}
