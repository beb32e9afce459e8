//! The campaign's own wall time (BENCHMARKS.md, issue 15): `campaign.toml`'s worlds flown as
//! `swarm campaign` flies them (`sim::campaign::eval::outcomes`, chunks of 256 samples on
//! every core), without the files; the rate in agent-steps/s as the issue counts them (the
//! flown fleet: vehicles x steps x samples x controllers) and the time a 10,000-sample
//! campaign would take at that rate.
//!
//! `CAMPAIGN_SAMPLES` (default 512), `CAMPAIGN_CONTROLLERS` (default `hinf-i`, comma separated,
//! `all` for the file's), `CAMPAIGN_THREADS` (default: every core).

use sim::campaign::eval::outcomes;
use sim::campaign::run::CHUNK;
use sim::campaign::CampaignConfig;
use std::time::Instant;

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn main() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../campaign.toml");
    let text = std::fs::read_to_string(path).expect("campaign.toml beside the workspace");
    let mut config = CampaignConfig::from_toml(&text).expect("campaign.toml parses");
    let samples: u64 = env_or("CAMPAIGN_SAMPLES", 512);
    let controllers: String = env_or("CAMPAIGN_CONTROLLERS", "hinf-i".to_string());
    if controllers != "all" {
        config.controllers = Some(controllers.split(',').map(str::to_string).collect());
    }
    config.samples = Some(samples);
    let campaign = config.validate().expect("a valid campaign");
    let threads = env_or("CAMPAIGN_THREADS", std::thread::available_parallelism().map_or(1, |n| n.get()));
    let vehicles = campaign.sample(0).expect("sample 0")[0].followers() as u64 + 1;
    let steps = campaign.sample(0).expect("sample 0")[0].steps();
    let started = Instant::now();
    let mut first = 0;
    let mut success = 0u64;
    while first < samples {
        let count = CHUNK.min(samples - first);
        let o = outcomes(&campaign, first, count, threads).expect("samples fly");
        success += o.iter().flat_map(|s| &s.flights).filter(|f| f.finite && f.rmse_m <= 0.05).count() as u64;
        first += count;
    }
    let wall = started.elapsed().as_secs_f64();
    let flights = samples * campaign.controllers.len() as u64;
    let agent_steps = (flights * vehicles * steps) as f64;
    let rate = agent_steps / wall;
    let ten_k = 10_000.0 * campaign.controllers.len() as f64 * (vehicles * steps) as f64 / rate;
    println!("campaign: {samples} samples x {} controllers on {threads} threads", campaign.controllers.len());
    println!("wall {wall:.2} s, {rate:.3e} agent-steps/s, {success} of {flights} flights within 5 cm");
    println!("10,000 samples at this rate: {ten_k:.0} s (target 180 s)");
}
