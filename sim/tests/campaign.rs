//! Campaigns end to end: a sampled world that restates a named circumstance flies it to the
//! bit, and a campaign's files are byte-equal whatever the thread count.

use sim::campaign::eval::{evaluate, FlightMetrics};
use sim::campaign::run::run_local;
use sim::campaign::CampaignConfig;
use sim::runner;
use sim::{Circumstance, ControllerKind, RunSpec, Scenario};
use std::fs;

fn campaign(text: &str) -> sim::campaign::Campaign {
    CampaignConfig::from_toml(text).expect("parses").validate().expect("valid")
}

/// The disturbed circumstance written as fixed parameters: pulses of -2, 2, 2 N on x, z, y at
/// path1's 10, 20, 30 s and the paper's attitude sinusoid on every vehicle; +30 % mass and
/// inertia likewise. Both must fly exactly the circumstance's flight.
#[test]
fn a_world_of_fixed_values_flies_the_named_circumstance() {
    let head = "samples = 1\ncontrollers = [\"hinf\", \"ibs\"]\n[mission]\nscenario = \"path1\"\nduration_s = 36.0\n";
    let disturbed = campaign(&format!(
        "{head}[params]\npulse_x_force_n = {{ fixed = -2.0 }}\npulse_z_force_n = \
            {{ fixed = 2.0 }}\npulse_y_force_n = {{ fixed = 2.0 }}\nattitude_scale = \
            {{ fixed = 1.0 }}\n"
    ));
    let heavy = campaign(&format!(
        "{head}[params]\nmass_factor = {{ fixed = 1.3 }}\ninertia_x_factor = \
            {{ fixed = 1.3 }}\ninertia_y_factor = {{ fixed = 1.3 }}\ninertia_z_factor = \
            {{ fixed = 1.3 }}\n"
    ));
    for (c, circumstance) in [(disturbed, Circumstance::Disturbed), (heavy, Circumstance::Plus30)] {
        let sampled = c.sample(0).expect("sample");
        for (spec, kind) in sampled.iter().zip([ControllerKind::Hinf, ControllerKind::Ibs]) {
            let mut named =
                RunSpec::new(Scenario::named("path1").expect("known"), circumstance, kind, 1).expect("gains");
            named.duration_s = 36.0;
            assert_eq!(spec.agents(true), named.agents(true), "{circumstance} {kind}");
            assert_eq!(spec.pulses(), named.pulses());
            let (a, b) = (runner::evaluate(spec, &mut []), runner::evaluate(&named, &mut []));
            let m = FlightMetrics::from_run(&a, 0.0);
            // Debug text, so the NaN of "no pulses" compares equal to itself.
            assert_eq!(
                format!("{m:?}"),
                format!("{:?}", FlightMetrics::from_run(&b, 0.0)),
                "{circumstance} {kind}"
            );
            assert_eq!(m.recovery_s.is_nan(), circumstance == Circumstance::Plus30);
        }
    }
}

#[test]
fn one_and_two_threads_write_the_same_bytes() {
    let c = campaign(
        "samples = 6\nseed = 42\ncontrollers = [\"hinf\", \"ibs\"]\n[mission]\nscenario = \
            \"path1\"\nduration_s = 14.0\ndt_s = 0.002\n[params]\nmass_factor = \
            { uniform = [0.7, 1.3] }\npulse_y_force_n = { choice = [-2.0, 2.0] }\npulse_y_start_s = \
            { uniform = [10.5, 12.0] }\ndelay_steps = { uniform = [0, 25] }\ngust_x_n = \
            { uniform = [0.0, 0.3] }\n",
    );
    let base = std::env::temp_dir().join(format!("campaign-threads-{}", std::process::id()));
    let mut files = Vec::new();
    for threads in [1, 2] {
        let dir = base.join(threads.to_string());
        let mut ticks = Vec::new();
        let summary =
            run_local(&c, &dir, "threads", threads, &mut |done, total, _| ticks.push((done, total)))
                .expect("runs");
        assert_eq!(summary.samples(), 6);
        assert_eq!(ticks.last(), Some(&(6, 6)));
        let mut names: Vec<String> = fs::read_dir(&dir)
            .expect("dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into())
            .collect();
        names.sort();
        let contents: Vec<(String, Vec<u8>)> = names
            .into_iter()
            .filter(|n| n != "CAMPAIGN.md") // it states the wall time
            .map(|n| (n.clone(), fs::read(dir.join(&n)).expect("read")))
            .collect();
        files.push(contents);
    }
    assert_eq!(files[0], files[1]);
    let csv = String::from_utf8(files[0].iter().find(|(n, _)| n == "samples.csv").expect("csv").1.clone())
        .expect("utf8");
    assert_eq!(csv.lines().count(), 7);
    assert!(
        csv.starts_with(
            "sample,mass_factor,pulse_y_force_n,pulse_y_start_s,gust_x_n,delay_steps,hinf.rmse_after_m"
        ),
        "{csv}"
    );
    let md = fs::read_to_string(base.join("1/CAMPAIGN.md")).expect("md");
    assert!(md.contains("## What the numbers say") && md.contains("Paired"), "{md}");
    // The same flights, scalar, one by one: the chunked evaluation changes nothing.
    let specs = c.sample(3).expect("sample");
    let direct: Vec<FlightMetrics> = evaluate(&specs, 1);
    let row = csv.lines().nth(4).expect("sample 3");
    assert!(row.starts_with("3,"));
    assert!(row.contains(&format!(",{},", direct[0].rmse_m)), "{row} vs {direct:?}");
    let _ = fs::remove_dir_all(&base);
}

/// The batched core and the scalar runner give the same flights, to the bit: every sampled
/// parameter kind (body, pulses, wind, gusts, attitude, offsets, delay, gains) and more worlds
/// than one block holds.
#[test]
fn the_batched_evaluation_equals_the_scalar_reference() {
    let c = campaign(
        "samples = 10\nseed = 3\ncontrollers = [\"hinf\", \"ibs\", \
            \"hinf-i\"]\n[mission]\nscenario = \"path1\"\nduration_s = 13.0\ndt_s = \
            0.002\n[params]\nmass_factor = { uniform = [0.7, 1.3] }\ninertia_z_factor = \
            { uniform = [0.7, 1.3] }\nkf_factor = { uniform = [0.9, 1.1] }\npulse_z_force_n = \
            { uniform = [-2.0, 2.0] }\npulse_z_start_s = { uniform = [10.5, 11.5] }\nwind_x_n = \
            { uniform = [-0.2, 0.2] }\ngust_y_n = { uniform = [0.0, 0.3] }\nattitude_scale = \
            { uniform = [0.0, 1.0] }\noffset_y_m = { uniform = [-0.3, 0.3] }\ndelay_steps = \
            { choice = [0, 5, 20] }\ngamma = { uniform = [1.6, 3.0] }\n",
    );
    let specs: Vec<RunSpec> = (0..c.samples).flat_map(|s| c.sample(s).expect("sample")).collect();
    let batched = evaluate(&specs, 2);
    let scalar = sim::campaign::eval::evaluate_scalar(&specs, 2);
    assert_eq!(format!("{batched:?}"), format!("{scalar:?}"));
    assert!(batched.iter().all(|f| f.finite && !f.recovery_s.is_nan()), "every world pulsed: {batched:?}");
}
