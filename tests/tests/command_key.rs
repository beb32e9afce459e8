//! Commands that carry the coordinator's tag (`wire::auth`, issue 13): with a shared command
//! key, agents fly the coordinator's tagged assignments, ticks and events, and refuse (count
//! in `health.rejected_payloads`) an assignment published by anyone else, untagged or tagged
//! with another key, even when it is otherwise a plausible next epoch of their mission.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use integration_tests::{block_on, serial, spec, within, Probe, Swarm, TempDir};
use wire::auth::CommandKey;
use wire::keys::Key;
use wire::{AgentId, Assignment, ClockMode, Lifecycle};

#[test]
fn agents_refuse_commands_without_the_coordinators_tag() {
    let _serial = serial();
    block_on(async {
        let dir = TempDir::new("command-key");
        let key_file = dir.0.join("command.key");
        std::fs::write(&key_file, format!("{}\n", "5a".repeat(32))).expect("key file");
        let key_arg = key_file.to_str().expect("utf-8").to_owned();
        let flags = ["--command-key-file", key_arg.as_str()];
        let mut swarm = Swarm::new("command-key");
        swarm.start_coordinator_with(&flags);
        for id in 1..=2 {
            swarm.start_agent_with(id, &flags);
        }
        let probe = Probe::connect(&swarm).await;
        let seen: Arc<Mutex<Vec<Vec<u8>>>> = Arc::default();
        let sink = seen.clone();
        let assignment_key = Key::assignment(&swarm.prefix, AgentId(2)).to_string();
        let _sub = probe
            .session
            .declare_subscriber(assignment_key.clone())
            .callback(move |s| sink.lock().expect("lock").push(s.payload().to_bytes().to_vec()))
            .await
            .expect("subscriber");
        probe.wait_roster(2, Duration::from_secs(30)).await;
        let mission = probe.start(spec(1, ClockMode::Realtime, 14.0, 10)).await;
        probe.wait_lifecycle(mission, Lifecycle::Running, Duration::from_secs(20)).await;
        let real: Assignment = within(Duration::from_secs(10), "agent 2's real assignment", async {
            loop {
                if let Some(bytes) = seen.lock().expect("lock").first() {
                    return wire::decode(bytes).expect("decodes");
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
        .await;
        probe.until_mission_time(mission, 2.0).await;

        // The next epoch of the real mission, moved 3 m: untagged, then tagged with another key.
        let mut forged = real.clone();
        forged.epoch += 1;
        if let Some(g) = forged.geometry.as_mut() {
            g.d_m += 3.0;
        }
        let payload = wire::encode(&forged);
        let stranger = CommandKey::from_bytes(&[0xa5; 32]).expect("key");
        probe.session.put(&assignment_key, payload.clone()).await.expect("put");
        probe
            .session
            .put(&assignment_key, payload.clone())
            .attachment(stranger.tag(&assignment_key, &payload))
            .await
            .expect("put");

        let rejected = |probe: &Probe| {
            probe
                .states()
                .into_iter()
                .map(|(_, s)| s)
                .filter(|s| s.agent == AgentId(2) && s.mission == mission)
                .map(|s| (s.health.rejected_payloads, s.epoch))
                .max()
        };
        within(Duration::from_secs(10), "agent 2 counts both forgeries", async {
            while rejected(&probe).is_none_or(|(n, _)| n < 2) {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        })
        .await;
        probe.wait_lifecycle(mission, Lifecycle::Completed, Duration::from_secs(30)).await;
        let epochs: Vec<u64> = probe
            .states()
            .into_iter()
            .map(|(_, s)| s)
            .filter(|s| s.agent == AgentId(2) && s.mission == mission)
            .map(|s| s.epoch)
            .collect();
        assert!(epochs.iter().all(|&e| e == real.epoch), "agent 2 flew a forged epoch: {epochs:?}");
        eprintln!("agent 2: {:?} (rejected payloads, epoch) at the end", rejected(&probe));
    });
}
