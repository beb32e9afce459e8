//! hinf-i on light and heavy vehicles (MODEL-hinf-i.md section 7): 0.6-1.4 x the nominal mass on
//! path1 and path2, flown clean and in the first campaign's worst world (sample 165 of
//! `campaign.toml`, where hinf-i's follower used to fly 3.6 km away), and the batched core
//! equal to the scalar runner on those flights.

use sim::campaign::CampaignConfig;
use sim::metrics::RunMetrics;
use sim::runner::evaluate;
use sim::{ControllerKind, RunSpec};

/// The campaign's worst world for hinf-i.
const WORST_WORLD: u64 = 165;

/// `campaign.toml` flown on `scenario` (160 s, so that path2 has every pulse of the world).
fn campaign(scenario: &str) -> sim::campaign::Campaign {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../campaign.toml");
    let text = std::fs::read_to_string(path).expect("campaign.toml");
    let mission = format!("scenario = \"{scenario}\"\nduration_s = 160.0");
    let text = text.replace("scenario = \"path1\"", &mission);
    CampaignConfig::from_toml(&text).expect("parses").validate().expect("valid")
}

/// hinf-i's run of world `sample`, every vehicle's true mass set to `mass_factor` x nominal
/// (the world's own draw when `None`); everything else as drawn.
fn campaign_world(scenario: &str, sample: u64, mass_factor: Option<f64>) -> RunSpec {
    let c = campaign(scenario);
    let i = c.controllers.iter().position(|k| *k == ControllerKind::HinfI).expect("flown");
    let mut spec = c.sample(sample).expect("sample").swap_remove(i);
    let nominal_kg = spec.params.mass_kg;
    if let (Some(f), Some(w)) = (mass_factor, spec.world.as_mut()) {
        for v in &mut w.vehicles {
            v.truth.mass_kg = nominal_kg * f;
        }
    }
    spec
}

/// hinf-i on `scenario` with every vehicle `mass_factor` x nominal and nothing else changed.
fn mass_world(scenario: &str, mass_factor: f64) -> RunSpec {
    let text = format!(
        "samples = 1\ncontrollers = [\"hinf-i\"]\n[mission]\nscenario = \"{scenario}\"\n[params]\n\
         mass_factor = {{ fixed = {mass_factor} }}\n"
    );
    let c = CampaignConfig::from_toml(&text).expect("parses").validate().expect("valid");
    c.sample(0).expect("sample").swap_remove(0)
}

/// (leader, worst follower) RMS error after the transient [m].
fn errors(m: &RunMetrics) -> (f64, f64) {
    assert!(m.finite);
    let after = |i: usize| m.vehicles[i].rmse_after_m.expect("flown after the transient");
    (after(0), (1..m.vehicles.len()).map(after).fold(0.0, f64::max))
}

const MASSES: [f64; 9] = [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4];

/// Measured: 0.1 mm or less for both vehicles at every mass on both paths. (Before the 0.3 g
/// floor held for the whole vertical demand, path2's follower at 0.6 and 0.65, starting 2 m
/// and 0.52 rad off its slot, was held in a tilt limit cycle about 2 m away: 2.41 m RMSE.)
#[test]
fn a_light_or_heavy_vehicle_flies_the_paths_without_offset() {
    for scenario in ["path1", "path2"] {
        for m in MASSES.into_iter().chain([0.65]) {
            let (leader, follower) = errors(&evaluate(&mass_world(scenario, m), &mut []));
            assert!(leader < 1e-3 && follower < 1e-3, "{scenario} x{m}: {leader} m, {follower} m");
        }
    }
}

/// Measured (leader / follower RMSE after the transient): path1 17.1 / 19.5 mm at 0.6 down to
/// 7.4 / 10.8 mm at 1.4; path2 15.0 / 25.3 mm at 0.6 down to 7.4 / 19.5 mm at 1.4. Before the
/// thrust-to-mass estimate and the yaw bound both vehicles diverged at 0.6 on both paths and
/// the follower at the world's own mass (path1: 3590 m); before the torque limit at the floor
/// path2's follower at 0.6, starting 2 m and 0.52 rad off its slot under this world's attitude
/// disturbance, clipped rotors with its tilt saturated and climbed away (8.0 m RMSE).
#[test]
fn the_campaigns_worst_world_stays_within_a_few_centimetres_from_0_6_to_1_4_mass() {
    for scenario in ["path1", "path2"] {
        for m in std::iter::once(None).chain(MASSES.into_iter().chain([0.65]).map(Some)) {
            let (leader, follower) = errors(&evaluate(&campaign_world(scenario, WORST_WORLD, m), &mut []));
            assert!(leader < 0.02, "{scenario} x{m:?}: leader {leader} m");
            assert!(follower < 0.03, "{scenario} x{m:?}: follower {follower} m");
        }
    }
}

/// The bounded yaw feedforward, the thrust-to-mass estimate, the thrust floor and the torque
/// limit at the floor in the batched core: world 165 at 0.6, 1.0 and 1.4 x nominal mass on
/// path2 in one block, and a clean light path1, equal to the scalar runner to the bit.
#[test]
fn the_batched_core_flies_the_light_worlds_as_the_scalar_runner() {
    let mut specs: Vec<RunSpec> =
        [0.6, 1.0, 1.4].into_iter().map(|m| campaign_world("path2", WORST_WORLD, Some(m))).collect();
    for s in &mut specs {
        s.duration_s = 70.0; // past the world's first pulse (60.1 s)
    }
    let mut light = mass_world("path1", 0.6);
    light.duration_s = 20.0;
    specs.push(light);
    let json = |m: &RunMetrics| serde_json::to_string(m).expect("metrics serialise");
    let want: Vec<String> = specs.iter().map(|s| json(&evaluate(s, &mut []))).collect();
    let got: Vec<String> = sim::batch::run(&specs, 2).iter().map(json).collect();
    assert_eq!(got, want);
}
