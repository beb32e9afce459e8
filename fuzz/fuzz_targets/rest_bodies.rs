//! The REST entry points without a network: the JSON body parser and validation of
//! `POST /api/missions` and `POST /api/missions/{id}/formation`, the mission id of a path and
//! the `hz` query of the telemetry routes. Whatever the web accepts must also be within the
//! bounds the coordinator checks (it would refuse it otherwise).
#![no_main]

use libfuzzer_sys::fuzz_target;
use web::api::body::{FormationChangeBody, MissionBody};
use web::{validate, ws};
use wire::AgentId;

fuzz_target!(|data: &[u8]| {
    let Some((&kind, rest)) = data.split_first() else { return };
    let roster: Vec<AgentId> = (0..u32::from(kind >> 4)).map(AgentId).collect();
    match kind % 4 {
        0 => {
            if let Ok(body) = validate::parse::<MissionBody>(rest) {
                if let Ok(spec) = validate::mission(&body, &roster) {
                    if let Err(e) = wire::bounds::mission_spec(&spec) {
                        panic!("the web accepted what the coordinator refuses: {e}");
                    }
                }
            }
        }
        1 => {
            if let Ok(body) = validate::parse::<FormationChangeBody>(rest) {
                let scenario = validate::scenario_of(&MissionBody::default()).expect("path1");
                let followers = u32::from(kind >> 4) + 1;
                if let Ok((Some(f), _)) = validate::formation_change(&body, &scenario, followers, &roster) {
                    if let Err(e) = wire::bounds::formation("formation", &f) {
                        panic!("the web accepted a formation the coordinator refuses: {e}");
                    }
                }
            }
        }
        2 => {
            let _ = ws::rate(Some(&String::from_utf8_lossy(rest)));
        }
        _ => {
            let _ = web::api::missions::mission_id(&String::from_utf8_lossy(rest));
        }
    }
});
