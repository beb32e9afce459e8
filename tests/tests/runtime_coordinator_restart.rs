//! Coordinator loss mid-mission (realtime, real processes): the coordinator runs as a client
//! of a separate router (as with zenohd in `deploy/`), is SIGKILLed while 1 + 2 agents fly, and
//! restarted. The agents keep flying meanwhile; the new coordinator rebuilds its roster from
//! liveliness, adopts the mission from the agents' states and assignments (status answers with
//! it), refuses a client's retried start instead of flying a second mission, reforms it (a new
//! leader), and the mission completes.

use std::time::{Duration, Instant};

use integration_tests::{block_on, serial, spec, within, Probe, Proc, Swarm};
use wire::{AgentId, ClockMode, Lifecycle, MissionReply, MissionRequest, Mode, Role};

fn coordinator(swarm: &Swarm) -> Proc {
    let args = ["--prefix", swarm.prefix.as_str(), "--connect", swarm.endpoint.as_str()];
    Proc::spawn("coordinator", &args.map(str::to_owned))
}

#[test]
fn a_restarted_coordinator_adopts_the_running_mission_and_it_completes() {
    let _serial = serial();
    block_on(async {
        let mut swarm = Swarm::new("restart");
        let router_prefix = format!("{}-router", swarm.prefix);
        let _router = Proc::spawn(
            "coordinator",
            &["--prefix", router_prefix.as_str(), "--listen", swarm.endpoint.as_str()].map(str::to_owned),
        );
        swarm.coordinator = Some(coordinator(&swarm));
        for id in 1..=3 {
            swarm.start_agent(id);
        }
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(3, Duration::from_secs(20)).await;
        let request = spec(2, ClockMode::Realtime, 20.0, 10);
        let mission = probe.start(request.clone()).await;
        probe.until_mission_time(mission, 4.0).await;

        if let Some(mut c) = swarm.coordinator.take() {
            c.kill();
        }
        let killed_at = probe.states().iter().map(|(_, s)| s.time_s).fold(0.0, f64::max);
        probe.until_mission_time(mission, killed_at + 2.0).await;
        let flying = probe
            .states()
            .iter()
            .filter(|(_, s)| s.mission == mission && s.time_s > killed_at + 1.0)
            .all(|(_, s)| s.mode == Mode::Flying);
        assert!(flying, "every agent keeps flying without its coordinator");

        swarm.coordinator = Some(coordinator(&swarm));
        probe.wait_roster(3, Duration::from_secs(20)).await;
        let reply = probe.request(&MissionRequest::Start(request)).await;
        let MissionReply::Refused { reason } = reply else { panic!("a second mission: {reply:?}") };
        assert!(reason.contains(&format!("mission {mission} is Running")), "{reason}");
        let MissionReply::Status(report) = probe.request(&MissionRequest::Status { mission: None }).await
        else {
            panic!("no status")
        };
        assert_eq!(
            (report.mission, report.lifecycle, report.leader),
            (mission, Lifecycle::Running, Some(AgentId(1))),
            "the running mission, adopted"
        );
        // The adopted mission has its plan back (from the agents' assignments): it reforms.
        let reform = MissionRequest::Reform { mission, formation: None, leader: Some(AgentId(2)) };
        let MissionReply::Reformed { epoch, leader, .. } = probe.request(&reform).await else {
            panic!("the adopted mission was not reformed")
        };
        assert_eq!(leader, AgentId(2));
        let reformed_at = Instant::now();
        within(Duration::from_secs(10), "every member flies the reform's epoch", async {
            loop {
                let states = probe.states();
                let role_of = |id: u32| {
                    states
                        .iter()
                        .filter(|(t, s)| *t > reformed_at && s.agent == AgentId(id) && s.epoch == epoch)
                        .map(|(_, s)| s.role)
                        .next_back()
                };
                if role_of(2) == Some(Role::Leader)
                    && [1, 3].iter().all(|id| role_of(*id) == Some(Role::Follower))
                {
                    return;
                }
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
        .await;
        probe.wait_lifecycle(mission, Lifecycle::Completed, Duration::from_secs(40)).await;
        println!(
            "mission {mission} adopted after a coordinator restart at t = {killed_at:.1} s, reformed \
             (epoch {epoch}, leader 2) and completed"
        );
    });
}
