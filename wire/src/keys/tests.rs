//! Keys: spelling, text and zenoh round trips, pattern matching against zenoh.

use super::*;

fn prefix(s: &str) -> Prefix {
    Prefix::new(s).expect("valid prefix")
}

fn all_keys(p: &Prefix, agent: AgentId) -> Vec<Key> {
    vec![
        Key::state(p, agent),
        Key::assignment(p, agent),
        Key::ack(p, agent),
        Key::history(p, agent),
        Key::current(p, agent),
        Key::clock(p),
        Key::event(p),
        Key::command(p),
        Key::journal(p),
        Key::agent_presence(p, agent),
        Key::coordinator_presence(p),
        Key::estop(p),
        Key::agent_event(p, agent),
        Key::beacon(p, agent),
    ]
}

fn all_patterns(p: &Prefix) -> Vec<Pattern> {
    vec![
        Pattern::States { prefix: p.clone() },
        Pattern::Beacons { prefix: p.clone() },
        Pattern::Acks { prefix: p.clone() },
        Pattern::Assignments { prefix: p.clone() },
        Pattern::AgentEvents { prefix: p.clone() },
        Pattern::Events { prefix: p.clone() },
        Pattern::AgentPresence { prefix: p.clone() },
        Pattern::AllPresence { prefix: p.clone() },
        Pattern::StatesEverywhere,
        Pattern::Everything { prefix: p.clone() },
    ]
}

#[test]
fn every_key_has_the_documented_spelling() {
    let p = prefix("t1");
    let spelled: Vec<String> = all_keys(&p, AgentId(5)).iter().map(Key::to_string).collect();
    assert_eq!(
        spelled,
        [
            "swarm/t1/agent/5/state",
            "swarm/t1/agent/5/assignment",
            "swarm/t1/agent/5/ack",
            "swarm/t1/agent/5/history",
            "swarm/t1/agent/5/current",
            "swarm/t1/clock",
            "swarm/t1/event",
            "swarm/t1/command",
            "swarm/t1/journal",
            "swarm/t1/presence/agent/5",
            "swarm/t1/presence/coordinator",
            "swarm/t1/estop",
            "swarm/t1/agent/5/event",
            "swarm/t1/agent/5/beacon",
        ]
    );
}

#[test]
fn every_key_round_trips_through_text_and_zenoh() {
    for p in [prefix("a"), prefix("Run_2024-07-01"), prefix(&"z".repeat(64))] {
        for agent in [AgentId(0), AgentId(17), AgentId(u32::MAX)] {
            for key in all_keys(&p, agent) {
                let text = key.to_string();
                assert_eq!(text.parse::<Key>(), Ok(key.clone()));
                let ke = key.to_keyexpr().unwrap();
                assert_eq!(ke.as_str(), text);
                assert_eq!(ke.as_str().parse::<Key>(), Ok(key.clone()));
            }
        }
    }
}

#[test]
fn accessors_report_prefix_and_agent() {
    let p = prefix("x");
    assert_eq!(Key::ack(&p, AgentId(9)).agent(), Some(AgentId(9)));
    assert_eq!(Key::clock(&p).agent(), None);
    assert!(all_keys(&p, AgentId(1)).iter().all(|k| k.prefix() == &p));
}

#[test]
fn foreign_and_malformed_keys_are_errors() {
    let unknown = [
        "",
        "swarm",
        "swarm/p",
        "other/p/clock",
        "swarm/p/agent/1",
        "swarm/p/agent/1/state/extra",
        "swarm/p/agent/1/status",
        "swarm/p/presence",
        "swarm/p/presence/agent",
        "swarm/p/clock/",
    ];
    for key in unknown {
        assert!(matches!(key.parse::<Key>(), Err(KeyError::Unknown { .. })), "{key:?}");
    }
    for key in [
        "swarm/*/clock",
        "swarm//clock",
        "swarm/p/agent/*/state",
        "swarm/p/agent/01/ack",
        "swarm/*/a/b/c/d/e",
    ] {
        assert!(matches!(key.parse::<Key>(), Err(KeyError::Id { .. })), "{key:?}");
    }
}

#[test]
fn agent_of_is_the_parsed_keys_agent() {
    // Every key of up to six segments from words that make and break keys.
    let words = ["swarm", "p", "*", "", "agent", "3", "01", "state", "presence", "coordinator"];
    let mut keys = vec![String::new()];
    let mut layer = vec![String::new()];
    for _ in 0..6 {
        layer = layer
            .iter()
            .flat_map(|k| {
                words.iter().map(move |w| if k.is_empty() { (*w).to_owned() } else { format!("{k}/{w}") })
            })
            .collect();
        keys.extend(layer.iter().cloned());
    }
    for p in ["p", "fleet_1-a"] {
        keys.extend(all_keys(&prefix(p), AgentId(u32::MAX)).iter().map(ToString::to_string));
    }
    keys.push(format!("swarm/{}/agent/1/ack", "x".repeat(crate::PREFIX_MAX_LEN + 1)));
    keys.push("swarm/p/agent/4294967296/state".into());
    for key in &keys {
        assert_eq!(Key::agent_of(key), key.parse::<Key>().ok().and_then(|k| k.agent()), "{key:?}");
    }
    assert_eq!(Key::agent_of("swarm/p/presence/agent/7"), Some(AgentId(7)));
}

#[test]
fn patterns_have_the_documented_spelling() {
    let spelled: Vec<String> = all_patterns(&prefix("t1")).iter().map(|p| p.to_string()).collect();
    assert_eq!(
        spelled,
        [
            "swarm/t1/agent/*/state",
            "swarm/t1/agent/*/beacon",
            "swarm/t1/agent/*/ack",
            "swarm/t1/agent/*/assignment",
            "swarm/t1/agent/*/event",
            "swarm/t1/**/event",
            "swarm/t1/presence/agent/*",
            "swarm/t1/presence/**",
            "swarm/*/agent/*/state",
            "swarm/t1/**",
        ]
    );
}

#[test]
fn pattern_matching_agrees_with_zenoh_intersection() {
    let (a, b) = (prefix("a"), prefix("b"));
    let keys: Vec<Key> = [&a, &b].into_iter().flat_map(|p| all_keys(p, AgentId(3))).collect();
    for pattern in all_patterns(&a) {
        let pe = pattern.to_keyexpr().unwrap();
        for key in &keys {
            let ke = key.to_keyexpr().unwrap();
            assert_eq!(pattern.matches(key), pe.intersects(&ke), "{pattern} vs {key}");
        }
    }
}
