//! SVG figures in the manner of the paper's figures 2-17 and 22: the 3-D path of every vehicle
//! with its reference, the yaw of each vehicle, and each leader-follower distance against `d`.
//! Written by hand (a few hundred bytes of SVG per series) to keep the build small.

use crate::fleet::Role;
use crate::runner::{Frame, Observer};
use control::follower_target;
use std::fmt::Write as _;

const COLORS: [&str; 8] =
    ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];
const W: f64 = 720.0;
const H: f64 = 440.0;
const MARGIN: (f64, f64, f64, f64) = (64.0, 24.0, 40.0, 48.0); // left, right, top, bottom

pub struct Series {
    pub name: String,
    pub color: &'static str,
    pub dashed: bool,
    pub points: Vec<(f64, f64)>,
}

/// Samples the run for figures every `every_steps` steps.
pub struct FigureSampler {
    every_steps: u64,
    roles: Vec<Role>,
    t: Vec<f64>,
    /// Per vehicle: position, reference position, yaw, distance to leader.
    pos: Vec<Vec<[f64; 3]>>,
    reference: Vec<Vec<[f64; 3]>>,
    yaw: Vec<Vec<f64>>,
    distance: Vec<Vec<f64>>,
}

impl FigureSampler {
    pub fn new(roles: Vec<Role>, every_steps: u64) -> Self {
        let n = roles.len();
        Self {
            every_steps: every_steps.max(1),
            roles,
            t: Vec::new(),
            pos: vec![Vec::new(); n],
            reference: vec![Vec::new(); n],
            yaw: vec![Vec::new(); n],
            distance: vec![Vec::new(); n],
        }
    }

    /// `(file name, svg)` of every figure.
    pub fn render(&self, title: &str) -> Vec<(String, String)> {
        let name = |i: usize| if i == 0 { "leader".to_string() } else { format!("follower {i}") };
        let mut paths = Vec::new();
        for i in 0..self.roles.len() {
            let c = COLORS[i % COLORS.len()];
            paths.push(Series {
                name: format!("{} reference", name(i)),
                color: c,
                dashed: true,
                points: self.reference[i].iter().map(|p| project(*p)).collect(),
            });
            paths.push(Series {
                name: name(i),
                color: c,
                dashed: false,
                points: self.pos[i].iter().map(|p| project(*p)).collect(),
            });
        }
        let mut yaw = Vec::new();
        for i in 0..self.roles.len() {
            yaw.push(Series {
                name: name(i),
                color: COLORS[i % COLORS.len()],
                dashed: false,
                points: self.t.iter().copied().zip(self.yaw[i].iter().copied()).collect(),
            });
        }
        let mut dist = Vec::new();
        for (i, role) in self.roles.iter().enumerate().skip(1) {
            let c = COLORS[i % COLORS.len()];
            dist.push(Series {
                name: format!("|p_L - p_F{i}|"),
                color: c,
                dashed: false,
                points: self.t.iter().copied().zip(self.distance[i].iter().copied()).collect(),
            });
            if let Role::Follower(g) = role {
                let (t0, t1) =
                    (self.t.first().copied().unwrap_or(0.0), self.t.last().copied().unwrap_or(1.0));
                dist.push(Series {
                    name: format!("d = {} m", g.d_m),
                    color: c,
                    dashed: true,
                    points: vec![(t0, g.d_m), (t1, g.d_m)],
                });
            }
        }
        vec![
            (
                "path3d.svg".into(),
                chart(&format!("{title}: 3-D path (isometric view)"), "", "", &paths, false),
            ),
            ("yaw.svg".into(), chart(&format!("{title}: yaw"), "t [s]", "psi [rad]", &yaw, true)),
            (
                "distance.svg".into(),
                chart(&format!("{title}: leader-follower distance"), "t [s]", "distance [m]", &dist, true),
            ),
        ]
    }
}

impl Observer for FigureSampler {
    fn observe(&mut self, frame: &Frame<'_>) {
        if !frame.k.is_multiple_of(self.every_steps) {
            return;
        }
        self.t.push(frame.t_s);
        let leader = frame.outcomes[0].leader_sample();
        for (i, o) in frame.outcomes.iter().enumerate() {
            let p = o.state.p;
            self.pos[i].push([p[0], p[1], p[2]]);
            let r = match self.roles[i] {
                Role::Leader => o.target.p,
                Role::Follower(g) => follower_target(&g, &leader).p,
            };
            self.reference[i].push([r[0], r[1], r[2]]);
            self.yaw[i].push(o.state.zeta[2]);
            self.distance[i].push((leader.p - p).norm());
        }
    }
}

/// Isometric projection: x to the lower right, y to the lower left, z up.
fn project(p: [f64; 3]) -> (f64, f64) {
    let (s, c) = 30f64.to_radians().sin_cos();
    ((p[0] - p[1]) * c, p[2] - (p[0] + p[1]) * s)
}

fn nice_step(span: f64) -> f64 {
    let raw = span / 6.0;
    let mag = 10f64.powf(raw.log10().floor());
    let norm = raw / mag;
    mag * if norm < 1.5 {
        1.0
    } else if norm < 3.5 {
        2.0
    } else if norm < 7.5 {
        5.0
    } else {
        10.0
    }
}

/// A line chart with axes, ticks (when `ticks`), and a legend.
pub fn chart(title: &str, x_label: &str, y_label: &str, series: &[Series], ticks: bool) -> String {
    let pts = series.iter().flat_map(|s| s.points.iter()).filter(|(x, y)| x.is_finite() && y.is_finite());
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = |a: f64, b: f64| {
        if (b - a).abs() < 1e-9 {
            (a - 0.5, b + 0.5)
        } else {
            (a - 0.04 * (b - a), b + 0.04 * (b - a))
        }
    };
    (x0, x1) = pad(x0, x1);
    (y0, y1) = pad(y0, y1);
    let (l, r, t, b) = MARGIN;
    let (pw, ph) = (W - l - r, H - t - b);
    let sx = |x: f64| l + (x - x0) / (x1 - x0) * pw;
    let sy = |y: f64| t + ph - (y - y0) / (y1 - y0) * ph;
    let mut svg = String::new();
    let _ = write!(svg, r##"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" "##);
    let _ = write!(svg, r##"viewBox="0 0 {W} {H}" font-family="sans-serif" font-size="12">"##);
    let _ = write!(svg, r##"<rect width="100%" height="100%" fill="white"/>"##);
    let _ = write!(
        svg,
        r##"<text x="{}" y="20" text-anchor="middle" font-size="14">{}</text>"##,
        W / 2.0,
        escape(title)
    );
    let _ = write!(svg, r##"<rect x="{l}" y="{t}" width="{pw}" height="{ph}" fill="none" stroke="#888"/>"##);
    if ticks {
        let step = nice_step(x1 - x0);
        let mut x = (x0 / step).ceil() * step;
        while x <= x1 {
            let _ = write!(
                svg,
                concat!(
                    r##"<line x1="{0:.1}" y1="{1}" x2="{0:.1}" y2="{2}" stroke="#eee"/>"##,
                    r##"<text x="{0:.1}" y="{3}" text-anchor="middle">{4}</text>"##,
                ),
                sx(x),
                t,
                t + ph,
                t + ph + 16.0,
                trim(x)
            );
            x += step;
        }
        let step = nice_step(y1 - y0);
        let mut y = (y0 / step).ceil() * step;
        while y <= y1 {
            let _ = write!(
                svg,
                r##"<line x1="{0}" y1="{1:.1}" x2="{2}" y2="{1:.1}" stroke="#eee"/><text x="{3}" y="{4:.1}" text-anchor="end">{5}</text>"##,
                l,
                sy(y),
                l + pw,
                l - 6.0,
                sy(y) + 4.0,
                trim(y)
            );
            y += step;
        }
        let _ = write!(
            svg,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            l + pw / 2.0,
            H - 10.0,
            escape(x_label)
        );
        let _ = write!(
            svg,
            r#"<text x="16" y="{}" text-anchor="middle" transform="rotate(-90 16 {})">{}</text>"#,
            t + ph / 2.0,
            t + ph / 2.0,
            escape(y_label)
        );
    }
    for s in series {
        let mut d = String::new();
        for (i, &(x, y)) in s.points.iter().filter(|(x, y)| x.is_finite() && y.is_finite()).enumerate() {
            let _ = write!(d, "{}{:.1},{:.1}", if i == 0 { "M" } else { " L" }, sx(x), sy(y));
        }
        let dash = if s.dashed { r#" stroke-dasharray="6 4""# } else { "" };
        let _ = write!(svg, r#"<path d="{d}" fill="none" stroke="{}" stroke-width="1.5"{dash}/>"#, s.color);
    }
    for (i, s) in series.iter().enumerate() {
        let y = t + 14.0 + 16.0 * i as f64;
        let dash = if s.dashed { r#" stroke-dasharray="6 4""# } else { "" };
        let _ = write!(
            svg,
            r#"<line x1="{}" y1="{y}" x2="{}" y2="{y}" stroke="{}" stroke-width="2"{dash}/><text x="{}" y="{}">{}</text>"#,
            l + pw - 170.0,
            l + pw - 146.0,
            s.color,
            l + pw - 140.0,
            y + 4.0,
            escape(&s.name)
        );
    }
    svg.push_str("</svg>\n");
    svg
}

fn trim(x: f64) -> String {
    let s = format!("{x:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chart_is_well_formed_svg() {
        let s = Series {
            name: "a<b".into(),
            color: "#000",
            dashed: true,
            points: vec![(0.0, 1.0), (1.0, 2.0), (f64::NAN, 0.0)],
        };
        let svg = chart("t", "x", "y", &[s], true);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("a&lt;b") && !svg.contains("NaN"));
    }
}
