//! The role table: its rendering in WIRE.md, who owns each key, and the zenoh section.

use super::*;
use crate::keys::{Key, Pattern};

fn prefix() -> Prefix {
    Prefix::new("fleet").expect("prefix")
}

/// Every principal of a deployment with agents 1, 2 and 3.
fn everyone() -> Vec<Principal> {
    let mut all = vec![Principal::Coordinator, Principal::Operator, Principal::Watcher, Principal::Web];
    all.extend((1..=3).map(|id| Principal::Agent(AgentId(id))));
    all.extend((1..=2).map(|id| Principal::Worker(AgentId(id))));
    all
}

fn who(access: Access, key: &Key) -> Vec<Principal> {
    let key = key.to_string();
    everyone().into_iter().filter(|p| allows(&prefix(), *p, access, &key)).collect()
}

#[test]
fn wire_md_shows_the_role_table_the_acl_is_generated_from() {
    let doc = include_str!("../../../WIRE.md");
    let (_, rest) = doc.split_once("<!-- roles-table -->\n").expect("WIRE.md has a roles-table marker");
    let (table, _) = rest.split_once("\n\n").unwrap_or((rest, ""));
    assert_eq!(format!("{table}\n"), markdown_table(), "WIRE.md section 8 differs from wire::acl::grants");
}

#[test]
fn each_key_is_written_only_by_its_owner() {
    use Principal::{Agent, Coordinator, Operator, Web};
    let p = prefix();
    let (two, three) = (AgentId(2), AgentId(3));
    // Every variant, so that a new key must be placed in the table.
    for key in [
        Key::state(&p, two),
        Key::assignment(&p, two),
        Key::ack(&p, two),
        Key::history(&p, two),
        Key::current(&p, two),
        Key::clock(&p),
        Key::event(&p),
        Key::command(&p),
        Key::journal(&p),
        Key::agent_presence(&p, two),
        Key::coordinator_presence(&p),
        Key::estop(&p),
        Key::agent_event(&p, two),
        Key::beacon(&p, two),
    ] {
        let (access, owners) = match &key {
            Key::State { .. } | Key::Beacon { .. } | Key::Ack { .. } | Key::AgentEvent { .. } => {
                (Access::Publish, vec![Agent(two)])
            }
            Key::Assignment { .. } | Key::Clock { .. } | Key::Event { .. } | Key::Journal { .. } => {
                (Access::Publish, vec![Coordinator])
            }
            Key::History { .. } | Key::Current { .. } => (Access::Serve, vec![Agent(two)]),
            Key::Command { .. } => (Access::Serve, vec![Coordinator]),
            Key::AgentPresence { .. } => (Access::Token, vec![Agent(two)]),
            Key::CoordinatorPresence { .. } => (Access::Token, vec![Coordinator]),
            Key::EStop { .. } => (Access::Publish, vec![Coordinator, Operator, Web]),
        };
        assert_eq!(who(access, &key), owners, "{access:?} on {key}");
    }
    // Only the coordinator asks an agent for its assignment (adopting a mission).
    assert_eq!(who(Access::Query, &Key::current(&p, two)), [Coordinator]);
    // The coordinator may ask itself (its health check does).
    assert_eq!(who(Access::Query, &Key::command(&p)), [Coordinator, Operator, Web], "only operators command");
    assert_eq!(
        who(Access::Subscribe, &Key::assignment(&p, three)),
        [Operator, Web, Agent(three)],
        "an agent reads only its own assignment"
    );
    let estop = format!("swarm/{p}/estop");
    let publishers: Vec<Principal> =
        everyone().into_iter().filter(|x| allows(&p, *x, Access::Publish, &estop)).collect();
    assert_eq!(publishers, [Coordinator, Operator, Web]);
}

#[test]
fn a_watcher_reads_states_and_events_and_nothing_else() {
    let p = prefix();
    let w = Principal::Watcher;
    assert!(allows(&p, w, Access::Subscribe, &Pattern::States { prefix: p.clone() }.to_string()));
    assert!(allows(&p, w, Access::Subscribe, &Key::event(&p).to_string()));
    assert!(allows(&p, w, Access::Subscribe, &Pattern::Events { prefix: p.clone() }.to_string()));
    assert!(allows(&p, w, Access::Subscribe, &Key::agent_event(&p, AgentId(9)).to_string()));
    assert!(allows(&p, w, Access::Subscribe, &Key::state(&p, AgentId(9)).to_string()));
    for denied in ["swarm/fleet/**", "swarm/fleet/agent/1/assignment", "swarm/other/agent/1/state", "**"] {
        assert!(!allows(&p, w, Access::Subscribe, denied), "{denied}");
    }
    for access in [Access::Publish, Access::Query, Access::Serve, Access::Token, Access::WatchPresence] {
        assert!(!allows(&p, w, access, "swarm/fleet/command"), "{access:?}");
    }
}

#[test]
fn principals_read_back_what_they_print_and_nothing_else() {
    for principal in everyone().into_iter().chain([Principal::Agent(AgentId(u32::MAX))]) {
        assert_eq!(principal.to_string().parse::<Principal>(), Ok(principal));
    }
    for bad in ["", "agent-", "agent-07", "agent-x", "Operator", "root", "worker-", "worker-x", "workers-1"] {
        assert!(bad.parse::<Principal>().is_err(), "{bad:?}");
    }
}

#[test]
fn the_generated_section_is_a_valid_zenoh_access_control() {
    for credential in [Credential::CertCommonName, Credential::Username] {
        let acl = access_control(&prefix(), &everyone(), credential);
        let mut config = zenoh::Config::default();
        config.insert_json5("access_control", &acl.to_string()).expect("zenoh accepts the section");
        assert_eq!(config.get_json("access_control/default_permission").expect("key"), "\"deny\"");
    }
    let acl = access_control(&prefix(), &[Principal::Agent(AgentId(3))], Credential::CertCommonName);
    assert_eq!(acl["subjects"], json!([{ "id": "agent-3", "cert_common_names": ["agent-3"] }]));
    let puts = acl["rules"]
        .as_array()
        .expect("rules")
        .iter()
        .find(|r| r["id"] == "agent-3/put/ingress")
        .expect("agent-3 may put");
    assert_eq!(
        puts["key_exprs"],
        json!([
            "swarm/fleet/agent/3/state",
            "swarm/fleet/agent/3/beacon",
            "swarm/fleet/agent/3/ack",
            "swarm/fleet/agent/3/event"
        ])
    );
}

#[test]
fn a_campaign_worker_serves_only_its_own_queryable_and_only_operators_farm() {
    use crate::campaign::CampaignKey;
    use Principal::{Operator, Web, Worker};
    let p = prefix();
    let (one, two) = (AgentId(1), AgentId(2));
    let worker = |w| CampaignKey::Worker { prefix: p.clone(), worker: w }.to_string();
    let presence = |w| CampaignKey::Presence { prefix: p.clone(), worker: w }.to_string();
    let holders = |access, key: &str| -> Vec<Principal> {
        everyone().into_iter().filter(|x| allows(&p, *x, access, key)).collect()
    };
    assert_eq!(holders(Access::Serve, &worker(one)), [Worker(one)]);
    assert_eq!(holders(Access::Serve, &worker(two)), [Worker(two)]);
    assert_eq!(holders(Access::Token, &presence(two)), [Worker(two)]);
    assert_eq!(holders(Access::Query, &worker(two)), [Operator, Web], "who farms");
    let pattern = CampaignKey::presence_pattern(&p);
    assert_eq!(holders(Access::WatchPresence, &pattern), [Operator, Web]);
    // A worker sees and writes no flight key, and no other worker's.
    for key in ["swarm/fleet/agent/1/state", "swarm/fleet/command", "swarm/fleet/estop", "swarm/fleet/**"] {
        for access in Access::ALL {
            assert!(!allows(&p, Worker(one), access, key), "{access:?} on {key}");
        }
    }
    assert!(!allows(&p, Worker(one), Access::Serve, "swarm/fleet/campaign/worker/*"));
    assert!(!allows(&p, Worker(one), Access::Query, &worker(two)));
}
