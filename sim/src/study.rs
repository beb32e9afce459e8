//! `swarm reproduce`: the paper's whole study, run in parallel on every core, and REPORT.md.
//!
//! The matrix: both paths x {nominal, disturbed, plus30, minus30} x every controller of
//! [`STUDIED`] (H-infinity, IBS, hinf-i); the leader-only case on both paths; the three flight
//! tests x {nominal, disturbed, mass20}.

use crate::config::OutputOptions;
use crate::metrics::RunMetrics;
use crate::mission::{ControllerKind, RunSpec};
use crate::output::{run_to_dir_recorded, OutputError, RecorderFactory, RunWriter};
use crate::runner::Observer;
use crate::scenario::{Circumstance, Scenario};
use std::fmt::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Case {
    pub scenario: &'static str,
    pub circumstance: Circumstance,
    pub controller: ControllerKind,
}

impl Case {
    pub fn dir_name(&self) -> String {
        format!("{}-{}-{}", self.scenario, self.circumstance, self.controller)
    }
}

/// The controllers of the study, side by side in every case: the paper's two and hinf-i.
pub const STUDIED: [ControllerKind; 3] = [ControllerKind::Hinf, ControllerKind::Ibs, ControllerKind::HinfI];

/// Every case of the study, each controller of [`STUDIED`] side by side.
pub fn matrix() -> Vec<Case> {
    use Circumstance::*;
    let mut pairs: Vec<(&'static str, Circumstance)> = Vec::new();
    for s in ["path1", "path2"] {
        for c in [Nominal, Disturbed, Plus30, Minus30, LeaderOnly] {
            pairs.push((s, c));
        }
    }
    for s in ["square", "helix", "eight"] {
        for c in [Nominal, Disturbed, Mass20] {
            pairs.push((s, c));
        }
    }
    pairs
        .into_iter()
        .flat_map(|(scenario, circumstance)| {
            STUDIED.map(|controller| Case { scenario, circumstance, controller })
        })
        .collect()
}

pub struct CaseResult {
    pub case: Case,
    pub metrics: RunMetrics,
}

/// Runs the cases on `threads` threads, writing each into `out/<case>/`; `progress` is told
/// after each finished case (done, total, case). Cases of one shape fly together in the
/// batched core ([`crate::batch`]), which gives the log, the figures and the metrics the
/// scalar runner would.
pub fn run_matrix(
    cases: &[Case],
    out: &Path,
    log_hz: f64,
    threads: usize,
    progress: &(dyn Fn(usize, usize, &Case) + Sync),
) -> Result<Vec<CaseResult>, OutputError> {
    run_matrix_recorded(cases, out, log_hz, threads, progress, None)
}

/// [`run_matrix`], each case also recorded by the recorder `recorder` makes (into its directory).
pub fn run_matrix_recorded(
    cases: &[Case],
    out: &Path,
    log_hz: f64,
    threads: usize,
    progress: &(dyn Fn(usize, usize, &Case) + Sync),
    recorder: Option<RecorderFactory<'_>>,
) -> Result<Vec<CaseResult>, OutputError> {
    let specs: Vec<Result<RunSpec, OutputError>> = cases.iter().map(|c| case_spec(c, out)).collect();
    let valid: Vec<usize> = (0..cases.len()).filter(|&i| specs[i].is_ok()).collect();
    let flyable: Vec<RunSpec> = valid.iter().filter_map(|&i| specs[i].as_ref().ok().cloned()).collect();
    let blocks: Vec<Vec<usize>> =
        crate::batch::plan(&flyable).into_iter().map(|b| b.into_iter().map(|j| valid[j]).collect()).collect();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<RunMetrics, OutputError>>>> =
        Mutex::new((0..cases.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| loop {
                let b = next.fetch_add(1, Ordering::Relaxed);
                let Some(members) = blocks.get(b) else { break };
                let members_specs: Vec<&RunSpec> =
                    members.iter().filter_map(|&i| specs[i].as_ref().ok()).collect();
                let flown = fly_block(&members_specs, members, cases, out, log_hz, recorder);
                for (i, r) in members.iter().copied().zip(flown) {
                    // A poisoned lock only means another worker panicked; its slot stays None.
                    if let Ok(mut slots) = results.lock() {
                        slots[i] = Some(r);
                    }
                    progress(done.fetch_add(1, Ordering::Relaxed) + 1, cases.len(), &cases[i]);
                }
            });
        }
    });
    let mut slots = results.into_inner().unwrap_or_else(|p| p.into_inner());
    for (i, spec) in specs.into_iter().enumerate() {
        if let Err(e) = spec {
            slots[i] = Some(Err(e));
        }
    }
    cases
        .iter()
        .zip(slots)
        .map(|(case, r)| match r {
            Some(Ok(metrics)) => Ok(CaseResult { case: *case, metrics }),
            Some(Err(e)) => Err(e),
            None => Err(OutputError::Io {
                path: out.join(case.dir_name()),
                source: std::io::Error::other("worker thread panicked"),
            }),
        })
        .collect()
}

fn case_spec(case: &Case, out: &Path) -> Result<RunSpec, OutputError> {
    let failed = |e: String| OutputError::Io { path: out.into(), source: std::io::Error::other(e) };
    let scenario = Scenario::named(case.scenario).map_err(|e| failed(e.to_string()))?;
    RunSpec::new(scenario, case.circumstance, case.controller, 1).map_err(|e| failed(e.to_string()))
}

fn title(case: &Case) -> String {
    format!("{} {} {}", case.scenario, case.circumstance, case.controller)
}

/// Flies one block of cases (`members`, their `specs`) in the batched core with a writer per
/// case; case by case through [`run_to_dir`] if the block cannot be formed.
fn fly_block(
    specs: &[&RunSpec],
    members: &[usize],
    cases: &[Case],
    out: &Path,
    log_hz: f64,
    recorder: Option<RecorderFactory<'_>>,
) -> Vec<Result<RunMetrics, OutputError>> {
    let opts = OutputOptions { log_hz };
    let one_by_one = || -> Vec<Result<RunMetrics, OutputError>> {
        members
            .iter()
            .zip(specs)
            .map(|(&i, spec)| {
                run_to_dir_recorded(spec, &opts, &out.join(cases[i].dir_name()), &title(&cases[i]), recorder)
            })
            .collect()
    };
    let Some(mut block) = crate::batch::Block::new(specs) else { return one_by_one() };
    let writers: Result<Vec<RunWriter>, OutputError> = members
        .iter()
        .zip(specs)
        .map(|(&i, spec)| {
            RunWriter::create(spec, &opts, &out.join(cases[i].dir_name()), &title(&cases[i]), recorder)
        })
        .collect();
    let mut writers = match writers {
        Ok(w) => w,
        Err(e) => {
            return members
                .iter()
                .map(|_| {
                    Err(OutputError::Io { path: out.into(), source: std::io::Error::other(e.to_string()) })
                })
                .collect()
        }
    };
    let mut observers: Vec<Vec<&mut dyn Observer>> = writers.iter_mut().map(RunWriter::observers).collect();
    block.run_observed(&mut observers);
    drop(observers);
    writers.into_iter().zip(block.finish()).map(|(w, m)| w.finish(m)).collect()
}

/// `-` for a metric that has no value (nothing sampled).
fn fmt_opt_m(x: Option<f64>) -> String {
    x.map_or("-".into(), fmt_m)
}

pub(crate) fn fmt_m(x: f64) -> String {
    if x >= 0.1 {
        format!("{x:.3}")
    } else {
        format!("{:.2} mm", x * 1000.0).replace(" mm", "e-3")
    }
}

pub(crate) fn worst_recovery(m: &RunMetrics) -> Option<Option<f64>> {
    let pulses: Vec<Option<f64>> =
        m.vehicles.iter().flat_map(|v| v.pulses.iter().map(|p| p.recovery_s)).collect();
    if pulses.is_empty() {
        return None;
    }
    Some(pulses.iter().try_fold(0.0f64, |acc, r| r.map(|r| acc.max(r))))
}

pub(crate) fn recovery_text(r: Option<Option<f64>>) -> String {
    match r {
        None => "-".into(),
        Some(None) => "not recovered".into(),
        Some(Some(s)) => format!("{s:.2} s"),
    }
}

fn l2_text(m: &RunMetrics) -> String {
    let gains: Vec<String> = m.vehicles.iter().filter_map(|v| v.l2_gain).map(|g| format!("{g:.3}")).collect();
    if gains.is_empty() {
        "-".into()
    } else {
        gains.join(" / ")
    }
}

/// REPORT.md: gains, the metrics table, figures, and what the numbers say about the paper's
/// claim that H-infinity has smaller errors and rejects disturbances faster than IBS.
pub fn report(results: &[CaseResult], spec: &RunSpec, wall_s: f64) -> String {
    let mut r = String::new();
    let g = &spec.hinf_gains;
    let d = &spec.hinf_design;
    let v3 = |v: &nalgebra::Vector3<f64>| format!("[{:.4}, {:.4}, {:.4}]", v[0], v[1], v[2]);
    let _ = writeln!(r, "# Reproduction of the H-infinity vs IBS formation study, with hinf-i\n");
    let _ = writeln!(
        r,
        "Generated by `swarm reproduce` ({} runs, {wall_s:.2} s wall). All numbers below are \
        computed by this code on every 1 ms step; nothing is copied from the paper. Errors are \
        in metres unless marked; `e-3` means millimetres.\n",
        results.len()
    );
    let _ = writeln!(r, "## Gains\n");
    let _ = writeln!(
        r,
        "H-infinity, designed by Theorem 2 from gamma = {}, W1 = {}, W2 = {}, W3 = {}, W4 = {}:\n",
        d.gamma,
        v3(&d.w1),
        v3(&d.w2),
        v3(&d.w3),
        v3(&d.w4)
    );
    let _ = writeln!(r, "| gain | x | y | z |\n|---|---|---|---|");
    for (name, v) in [("K_p", g.k_p), ("K_v", g.k_v), ("K_zeta", g.k_zeta), ("K_eta", g.k_eta)] {
        let _ = writeln!(r, "| {name} | {:.4} | {:.4} | {:.4} |", v[0], v[1], v[2]);
    }
    let i = &spec.ibs_gains;
    let _ = writeln!(
        r,
        "\nIBS: b = {}, c = {}, k = {}, integral protected against saturation (conditional \
            integration); attitude law K_zeta, K_eta as above.\n",
        v3(&i.b),
        v3(&i.c),
        v3(&i.k)
    );
    let hi = &spec.hinf_i_gains;
    let _ = writeln!(
        r,
        "hinf-i, Theorem 2 at gamma_T = sqrt(gamma^2 - 1) = {:.4} with the same weights, \
            observer bandwidth L = {} rad/s: K_p = {}, K_v = {}, K_zeta = {}, K_eta = {}.\n",
        spec.hinf_i_design.tracking_gamma().unwrap_or(f64::NAN),
        v3(&hi.observer_rad_s),
        v3(&hi.hinf.k_p),
        v3(&hi.hinf.k_v),
        v3(&hi.hinf.k_zeta),
        v3(&hi.hinf.k_eta)
    );
    let _ = writeln!(r, "## Metrics\n");
    let _ = writeln!(
        r,
        "After the {} s transient. `leader` = RMS |p_Ld - p_L|, `formation` = RMS |p_Fd - p_F|, \
        `distance` = RMS ||p_L - p_F| - d|, `peak` = largest formation error, `recovery` = \
        worst time from a pulse onset until every vehicle is back within {} cm of its \
        pulse-free twin for {} s, `L2` = empirical L2 gain leader / follower against the \
        undisturbed twin (Theorem 2 bounds the H-infinity loop by gamma = {}).\n",
        crate::metrics::TRANSIENT_S,
        crate::metrics::RECOVERY_BAND_M * 100.0,
        crate::metrics::RECOVERY_HOLD_S,
        d.gamma
    );
    let _ = writeln!(
        r,
        "| case | ctrl | leader | formation | distance | peak | overshoot | recovery | L2 \
        |\n|---|---|---|---|---|---|---|---|---|"
    );
    for res in results {
        let m = &res.metrics;
        let f = m.vehicles.get(1);
        let _ = writeln!(
            r,
            "| {} {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            res.case.scenario,
            res.case.circumstance,
            res.case.controller,
            fmt_opt_m(m.leader_rmse_after_m),
            fmt_opt_m(m.formation_rmse_after_m),
            fmt_opt_m(m.distance_rmse_after_m),
            fmt_opt_m(f.and_then(|f| f.peak_after_m)),
            f.and_then(|f| f.overshoot_m).map_or("-".into(), fmt_m),
            recovery_text(worst_recovery(m)),
            l2_text(m)
        );
    }
    r.push_str(&verdict(results, d.gamma));
    r.push_str(&crate::targets::hinf_i_section(results, d.gamma));
    r.push_str(&crate::targets::certificate(results, d.gamma));
    let _ = writeln!(r, "\n## Figures\n");
    let _ = writeln!(
        r,
        "Every case directory holds `path3d.svg`, `yaw.svg`, `distance.svg`, `metrics.json` and \
        `log.csv`. The paper's figures 2-17 and 22 correspond to:\n"
    );
    for res in results.iter().filter(|x| {
        matches!(
            x.case.circumstance,
            Circumstance::Nominal | Circumstance::LeaderOnly | Circumstance::Disturbed
        )
    }) {
        let dir = res.case.dir_name();
        let _ = writeln!(
            r,
            "- {dir}: [path]({dir}/path3d.svg), [yaw]({dir}/yaw.svg), [distance]({dir}/distance.svg)"
        );
    }
    r
}

/// The plain statement: per comparable pair, who has the smaller error and who recovers faster.
fn verdict(results: &[CaseResult], gamma: f64) -> String {
    let mut smaller = (0, 0, Vec::new());
    let mut faster = (0, 0, Vec::new());
    let mut l2 = Vec::new();
    for h in results.iter().filter(|x| x.case.controller == ControllerKind::Hinf) {
        let Some(b) = results.iter().find(|x| {
            x.case.controller == ControllerKind::Ibs
                && x.case.scenario == h.case.scenario
                && x.case.circumstance == h.case.circumstance
        }) else {
            continue;
        };
        let name = format!("{} {}", h.case.scenario, h.case.circumstance);
        // The larger of the leader's and the worst follower's error; no sample counts as none.
        let error = |m: &RunMetrics| {
            [m.formation_rmse_after_m, m.leader_rmse_after_m].into_iter().flatten().fold(0.0, f64::max)
        };
        let (eh, eb) = (error(&h.metrics), error(&b.metrics));
        smaller.1 += 1;
        if eh < eb {
            smaller.0 += 1;
        } else {
            smaller.2.push(format!("{name} (H-inf {}, IBS {})", fmt_m(eh), fmt_m(eb)));
        }
        if let (Some(rh), Some(rb)) = (worst_recovery(&h.metrics), worst_recovery(&b.metrics)) {
            faster.1 += 1;
            let better = match (rh, rb) {
                (Some(x), Some(y)) => x < y,
                (Some(_), None) => true,
                _ => false,
            };
            if better {
                faster.0 += 1;
            } else {
                faster.2.push(format!(
                    "{name} (H-inf {}, IBS {})",
                    recovery_text(Some(rh)),
                    recovery_text(Some(rb))
                ));
            }
        }
        for v in &h.metrics.vehicles {
            if let Some(g) = v.l2_gain {
                l2.push((name.clone(), v.role, g));
            }
        }
    }
    let mut s = String::from("\n## What the numbers say\n\n");
    let _ = writeln!(
        s,
        "The paper claims that H-infinity has smaller errors than IBS and rejects disturbances faster.\n"
    );
    let _ = writeln!(
        s,
        "- **Smaller error after the transient** (worse of leader and formation RMSE): \
        H-infinity is smaller in {} of {} cases.{}",
        smaller.0,
        smaller.1,
        list_exceptions(&smaller.2)
    );
    let _ = writeln!(
        s,
        "- **Faster recovery after force pulses**: H-infinity recovers faster in {} of {} disturbed cases.{}",
        faster.0,
        faster.1,
        list_exceptions(&faster.2)
    );
    let above: Vec<String> =
        l2.iter().filter(|(_, _, g)| *g > gamma).map(|(n, r, g)| format!("{n} {r} {g:.3}")).collect();
    let max = l2.iter().map(|x| x.2).fold(0.0, f64::max);
    let _ = writeln!(
        s,
        "- **L2 gain of the H-infinity loop**: largest measured {max:.3} against gamma = {gamma}; {}",
        if above.is_empty() {
            "every measured gain is within the Theorem 2 bound.".to_string()
        } else {
            format!(
                "above the bound in: {}. The cascade and attitude loop are outside the theorem.",
                above.join("; ")
            )
        }
    );
    let half = |(yes, total, _): &(usize, usize, Vec<String>)| match (*yes, *total) {
        (_, 0) => "was not measured",
        (y, t) if y == t => "holds in every case",
        (y, t) if 2 * y > t => "holds in most cases, not all",
        _ => "does not hold",
    };
    let verdict = format!(
        "In this reproduction, \"H-infinity has smaller errors\" {}; \"H-infinity rejects \
        disturbances faster\" {}.",
        half(&smaller),
        half(&faster)
    );
    let _ = writeln!(s, "\n{verdict}");
    s
}

fn list_exceptions(v: &[String]) -> String {
    if v.is_empty() {
        String::new()
    } else {
        format!(" Not in: {}.", v.join("; "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two cases of one shape fly in one block of the batched core: every file they write
    /// (log, metrics, figures) is byte for byte what the scalar runner writes.
    #[test]
    fn the_batched_study_writes_what_the_scalar_runner_writes() {
        let cases: Vec<Case> = [Circumstance::Nominal, Circumstance::Mass20]
            .map(|circumstance| Case { scenario: "square", circumstance, controller: ControllerKind::Hinf })
            .to_vec();
        let root = std::env::temp_dir().join(format!("sim-study-batch-{}", std::process::id()));
        let (batched, scalar) = (root.join("batched"), root.join("scalar"));
        let got = run_matrix(&cases, &batched, 5.0, 2, &|_, _, _| {}).expect("batched study");
        assert_eq!(
            crate::batch::plan(&cases.iter().map(|c| case_spec(c, &root).expect("spec")).collect::<Vec<_>>())
                .len(),
            1
        );
        for (case, result) in cases.iter().zip(&got) {
            let spec = case_spec(case, &root).expect("spec");
            let dir = scalar.join(case.dir_name());
            let want = crate::output::run_to_dir(&spec, &OutputOptions { log_hz: 5.0 }, &dir, &title(case))
                .expect("scalar run");
            assert_eq!(serde_json::to_string(&result.metrics).ok(), serde_json::to_string(&want).ok());
            let mut files: Vec<_> =
                std::fs::read_dir(&dir).expect("written").filter_map(Result::ok).collect();
            files.sort_by_key(|e| e.file_name());
            assert_eq!(files.len(), 5, "log, metrics and three figures");
            for f in files {
                let other = batched.join(case.dir_name()).join(f.file_name());
                let (a, b) = (std::fs::read(f.path()).expect("read"), std::fs::read(&other).expect("read"));
                assert!(a == b, "{} differs", other.display());
            }
        }
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn matrix_has_every_case_once() {
        let m = matrix();
        assert_eq!(m.len(), STUDIED.len() * (2 * 5 + 3 * 3));
        let mut names: Vec<String> = m.iter().map(Case::dir_name).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), m.len());
    }

    /// Counts the frames it sees into `frames.txt` of the staging directory.
    struct Counter {
        frames: u64,
        path: std::path::PathBuf,
    }

    impl crate::runner::Observer for Counter {
        fn observe(&mut self, _: &crate::runner::Frame<'_>) {
            self.frames += 1;
        }
    }

    impl crate::output::Recorder for Counter {
        fn finish(self: Box<Self>) -> std::io::Result<()> {
            std::fs::write(&self.path, self.frames.to_string())
        }
    }

    #[test]
    fn a_recorder_sees_every_step_and_its_file_lands_beside_the_log() {
        let out = std::env::temp_dir().join(format!("sim-recorded-{}", std::process::id()));
        let case = Case {
            scenario: "square",
            circumstance: Circumstance::Nominal,
            controller: ControllerKind::Hinf,
        };
        let make = |_: &RunSpec, staging: &Path| -> std::io::Result<Box<dyn crate::output::Recorder>> {
            Ok(Box::new(Counter { frames: 0, path: staging.join("frames.txt") }))
        };
        let results = run_matrix_recorded(&[case], &out, 5.0, 1, &|_, _, _| {}, Some(&make)).expect("runs");
        let dir = out.join(case.dir_name());
        let frames = std::fs::read_to_string(dir.join("frames.txt")).expect("the recorder's file");
        let _ = std::fs::remove_dir_all(&out);
        assert_eq!(frames, results[0].metrics.steps.to_string());
    }
}
