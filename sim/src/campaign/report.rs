//! CAMPAIGN.md and the campaign's SVG figures: a CDF of the formation error per controller,
//! the error against each sampled parameter (binned median and p90), and the sensitivity
//! ranking as bars.

use super::params::PARAMS;
use super::summary::{stats, Stats, Summary};
use crate::figures::{chart, Series};
use crate::svg;
use std::fmt::Write as _;

const COLORS: [&str; 8] =
    ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];
type Format = fn(f64) -> String;

/// Bins of the error-against-parameter figures.
const BINS: usize = 10;

fn mm(x: f64) -> String {
    if x.is_nan() {
        "-".into()
    } else if x.is_infinite() {
        "inf".into()
    } else {
        format!("{:.2}", x * 1000.0)
    }
}

fn secs(x: f64) -> String {
    if x.is_nan() {
        "-".into()
    } else if x.is_infinite() {
        "never".into()
    } else {
        format!("{x:.2}")
    }
}

fn pct(x: f64) -> String {
    format!("{:.1} %", 100.0 * x)
}

/// `(file name, svg)` of every figure.
pub fn figures(s: &Summary) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let cdf: Vec<Series> = s
        .controllers
        .iter()
        .enumerate()
        .map(|(c, k)| {
            let mut e: Vec<f64> = s.errors(c).into_iter().filter(|x| x.is_finite()).collect();
            e.sort_by(f64::total_cmp);
            let n = s.samples() as f64;
            Series {
                name: k.to_string(),
                color: COLORS[c % COLORS.len()],
                dashed: false,
                points: e.iter().enumerate().map(|(i, x)| (x * 1000.0, (i + 1) as f64 / n)).collect(),
            }
        })
        .collect();
    out.push((
        "cdf.svg".into(),
        chart("Formation RMSE after the transient: CDF", "RMSE [mm]", "fraction of samples [-]", &cdf),
    ));
    for (p, name) in s.param_names.iter().enumerate() {
        let (lo, hi) = s.param_bounds[p];
        let x: Vec<f64> = s.param(p).collect();
        let mut series = Vec::new();
        for (c, k) in s.controllers.iter().enumerate() {
            let e = s.errors(c);
            let mut bins: Vec<Vec<f64>> = vec![Vec::new(); BINS];
            for (xi, ei) in x.iter().zip(&e) {
                let b = if hi > lo { (((xi - lo) / (hi - lo)) * BINS as f64) as usize } else { 0 };
                bins[b.min(BINS - 1)].push(*ei);
            }
            let centre = |b: usize| lo + (b as f64 + 0.5) * (hi - lo) / BINS as f64;
            let line = |q: fn(&Stats) -> f64| -> Vec<(f64, f64)> {
                bins.iter()
                    .enumerate()
                    .filter(|(_, v)| !v.is_empty())
                    .map(|(b, v)| (centre(b), q(&stats(v.iter().copied())) * 1000.0))
                    .collect()
            };
            let color = COLORS[c % COLORS.len()];
            series.push(Series {
                name: format!("{k} median"),
                color,
                dashed: false,
                points: line(|s| s.p50),
            });
            series.push(Series { name: format!("{k} p90"), color, dashed: true, points: line(|s| s.p90) });
        }
        out.push((
            format!("vs_{name}.svg"),
            chart(&format!("Formation RMSE against {name}"), &axis_label(name), "RMSE [mm]", &series),
        ));
    }
    out.push(("sensitivity.svg".into(), bars(s)));
    out
}

/// A parameter's axis label: its name and the unit its documentation gives in brackets
/// (`[-]` for a ratio or a weight).
fn axis_label(name: &str) -> String {
    let doc = PARAMS.iter().find(|p| p.name == name).map_or("", |p| p.doc);
    let unit = doc.split_once('[').and_then(|(_, rest)| rest.split_once(']')).map_or("-", |(u, _)| u);
    format!("{name} [{unit}]")
}

/// |Spearman rho| of each parameter, largest first, one bar per controller, on a ticked axis
/// from 0 to 1; the legend below the axis.
fn bars(s: &Summary) -> String {
    let rho: Vec<Vec<f64>> = (0..s.controllers.len()).map(|c| s.sensitivity(c)).collect();
    let order = ranking(s, &rho);
    let (row, left, width) = (22.0, 170.0, 420.0);
    let per = row / s.controllers.len() as f64;
    let axis_y = 40.0 + row * order.len() as f64;
    let h = axis_y + 60.0 + 20.0 * s.controllers.len() as f64;
    let mut svg = svg::open(720.0, h, "Sensitivity: |Spearman rho| of each parameter against formation RMSE");
    // The grid first: the bars go over it.
    let step = 0.2;
    for v in svg::ticks(0.0, 1.0, step) {
        let x = left + v * width;
        let _ = write!(
            svg,
            concat!(
                r##"<line x1="{x:.1}" y1="40" x2="{x:.1}" y2="{axis_y}" stroke="#eee"/>"##,
                r##"<line x1="{x:.1}" y1="{axis_y}" x2="{x:.1}" y2="{}" stroke="#444"/>"##,
                r##"<text x="{x:.1}" y="{}" text-anchor="middle">{}</text>"##,
            ),
            axis_y + 5.0,
            axis_y + 18.0,
            svg::tick_label(v, step),
            x = x,
            axis_y = axis_y,
        );
    }
    for (r, &p) in order.iter().enumerate() {
        let y = 40.0 + row * r as f64;
        let _ = write!(
            svg,
            r#"<text x="{}" y="{:.1}" text-anchor="end">{}</text>"#,
            left - 6.0,
            y + row / 2.0 + 4.0,
            s.param_names[p]
        );
        for c in 0..s.controllers.len() {
            let v = rho[c][p];
            let len = if v.is_finite() { v.abs() * width } else { 0.0 };
            let _ = write!(
                svg,
                r#"<rect x="{left}" y="{:.1}" width="{len:.1}" height="{:.1}" fill="{}"/><text x="{:.1}" y="{:.1}">{}</text>"#,
                y + per * c as f64,
                per - 2.0,
                COLORS[c % COLORS.len()],
                left + len + 4.0,
                y + per * (c as f64 + 1.0) - 4.0,
                if v.is_finite() { format!("{v:+.2}") } else { "-".into() }
            );
        }
    }
    let _ = write!(
        svg,
        concat!(
            r##"<line x1="{left}" y1="{axis_y}" x2="{}" y2="{axis_y}" stroke="#444"/>"##,
            r##"<text x="{}" y="{}" text-anchor="middle">|Spearman rho| [-]</text>"##,
        ),
        left + width,
        left + width / 2.0,
        axis_y + 34.0,
        left = left,
        axis_y = axis_y,
    );
    for (c, k) in s.controllers.iter().enumerate() {
        let y = axis_y + 60.0 + 20.0 * c as f64;
        let _ = write!(
            svg,
            r#"<rect x="{left}" y="{}" width="14" height="10" fill="{}"/><text x="{}" y="{}">{k}</text>"#,
            y - 9.0,
            COLORS[c % COLORS.len()],
            left + 20.0,
            y
        );
    }
    svg::close(&mut svg);
    svg
}

/// Parameter indices by their largest |rho| over the controllers, largest first.
fn ranking(s: &Summary, rho: &[Vec<f64>]) -> Vec<usize> {
    let key = |p: usize| rho.iter().map(|r| r[p].abs()).filter(|x| x.is_finite()).fold(0.0, f64::max);
    let mut order: Vec<usize> = (0..s.param_names.len()).collect();
    order.sort_by(|&a, &b| key(b).total_cmp(&key(a)).then(a.cmp(&b)));
    order
}

/// CAMPAIGN.md: the setup, the tables, and what they say.
pub fn markdown(s: &Summary, title: &str, wall_s: f64, config_toml: &str) -> String {
    let mut r = String::new();
    let n = s.samples();
    let names: Vec<String> = s.controllers.iter().map(|c| c.to_string()).collect();
    let _ = writeln!(r, "# Campaign: {title}\n");
    let _ = writeln!(
        r,
        "Generated by `swarm campaign`: {n} sampled worlds, each flown by {} ({} flights) in \
        {wall_s:.1} s wall. Every controller flies the same worlds, so the comparisons are \
        paired. Errors in millimetres, after the {} s transient; `rmse` is the worst follower's \
        RMS formation error, `peak` its largest error, `recovery` the worst time from a pulse \
        onset until every vehicle is within {} cm of its pulse-free twin for {} s, `separation` \
        the smallest distance between any two vehicles over the flight.\n",
        names.join(" and "),
        n * names.len(),
        crate::metrics::TRANSIENT_S,
        crate::metrics::RECOVERY_BAND_M * 100.0,
        crate::metrics::RECOVERY_HOLD_S
    );
    let bound = format!(
        "rmse <= {} mm{}",
        mm(s.rmse_bound_m),
        s.min_separation_m.map_or(String::new(), |b| format!(" and separation >= {b} m"))
    );
    let _ = writeln!(r, "## What the numbers say\n");
    let success: Vec<_> = (0..names.len()).map(|c| s.success(c)).collect();
    for (c, k) in names.iter().enumerate() {
        let ok = success[c];
        let e = stats(s.errors(c).into_iter());
        let _ = writeln!(
            r,
            "- **{k}** keeps the formation within the bound ({bound}) in {} of the worlds (95 % \
            interval {} to {}); its 99th-percentile RMSE is {} mm, its worst {} mm.",
            pct(ok.rate),
            pct(ok.lo),
            pct(ok.hi),
            mm(e.p99),
            mm(e.max)
        );
    }
    if names.len() >= 2 {
        let p99: Vec<f64> = (0..names.len()).map(|c| stats(s.errors(c).into_iter()).p99).collect();
        let best = (0..names.len()).min_by(|&a, &b| p99[a].total_cmp(&p99[b])).unwrap_or(0);
        let _ = writeln!(
            r,
            "- **At the 99th percentile** the smallest RMSE is {}'s ({} mm).",
            names[best],
            mm(p99[best])
        );
        for a in 0..names.len() {
            for b in a + 1..names.len() {
                let w = s.wins(a, b);
                let verdict = if w.lo > 0.5 {
                    format!("{} is better in most worlds", names[a])
                } else if w.hi < 0.5 {
                    format!("{} is better in most worlds", names[b])
                } else {
                    "neither is better in most worlds at this sample size".into()
                };
                let _ = writeln!(
                    r,
                    "- **Paired**: {} has the smaller RMSE than {} in {} of the worlds (95 % interval {} to \
                    {}): {verdict}.",
                    names[a],
                    names[b],
                    pct(w.rate),
                    pct(w.lo),
                    pct(w.hi)
                );
            }
        }
    }
    let rho: Vec<Vec<f64>> = (0..names.len()).map(|c| s.sensitivity(c)).collect();
    let order = ranking(s, &rho);
    if !order.is_empty() {
        let top: Vec<String> = order
            .iter()
            .take(3)
            .map(|&p| {
                let per: Vec<String> =
                    names.iter().zip(&rho).map(|(k, r)| format!("{k} {:+.2}", r[p])).collect();
                format!("`{}` ({})", s.param_names[p], per.join(", "))
            })
            .collect();
        let _ = writeln!(
            r,
            "- **What drives the error** (Spearman rho against RMSE, sign = direction): {}.",
            top.join("; ")
        );
    }
    let _ = writeln!(r, "\n## Distributions\n");
    let _ = writeln!(
        r,
        "| controller | metric | mean | p50 | p90 | p99 | max | note |\n|---|---|---|---|---|---|---|---|"
    );
    for (c, k) in names.iter().enumerate() {
        let rows: [(&str, Stats, Format); 4] = [
            ("rmse [mm]", stats(s.flights(c).map(|f| f.rmse_m)), mm),
            ("peak [mm]", stats(s.flights(c).map(|f| f.peak_m)), mm),
            ("recovery [s]", stats(s.flights(c).map(|f| f.recovery_s)), secs),
            ("separation [mm]", stats(s.flights(c).map(|f| f.min_separation_m)), mm),
        ];
        for (name, st, f) in rows {
            let note =
                if st.infinite > 0 { format!("{} never recovered", st.infinite) } else { String::new() };
            let _ = writeln!(
                r,
                "| {k} | {name} | {} | {} | {} | {} | {} | {note} |",
                f(st.mean),
                f(st.p50),
                f(st.p90),
                f(st.p99),
                f(st.max)
            );
        }
        let bad = s.flights(c).filter(|f| !f.finite).count();
        if bad > 0 {
            let _ = writeln!(r, "| {k} | non-finite flights | {bad} | | | | | counted as failures |");
        }
    }
    let _ = writeln!(
        r,
        "\n## Sensitivity\n\n| parameter | range | {} |\n|---|---|{}",
        names.iter().map(|k| format!("rho {k}")).collect::<Vec<_>>().join(" | "),
        "---|".repeat(names.len())
    );
    for &p in &order {
        let (lo, hi) = s.param_bounds[p];
        let _ = writeln!(
            r,
            "| {} | [{lo}, {hi}] | {} |",
            s.param_names[p],
            rho.iter()
                .map(|x| if x[p].is_finite() { format!("{:+.3}", x[p]) } else { "-".into() })
                .collect::<Vec<_>>()
                .join(" | ")
        );
    }
    let _ = writeln!(
        r,
        "\n## Files\n\n`samples.csv` (one row per sample: drawn values, then every controller's \
        metrics), `samples.arrow` (the same table as an Arrow IPC file), [CDF](cdf.svg), \
        [sensitivity](sensitivity.svg), and the error against each parameter: {}.\n",
        s.param_names.iter().map(|n| format!("[{n}](vs_{n}.svg)")).collect::<Vec<_>>().join(", ")
    );
    let _ = writeln!(r, "## Configuration\n\n```toml\n{}```", config_toml);
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameter_axes_carry_the_documented_unit() {
        assert_eq!(axis_label("pulse_x_force_n"), "pulse_x_force_n [N]");
        assert_eq!(axis_label("delay_steps"), "delay_steps [steps]");
        assert_eq!(axis_label("mass_factor"), "mass_factor [-]");
    }
}
