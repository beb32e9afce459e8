//! SVG figures in the manner of the paper's figures 2-17 and 22: the path of every vehicle with
//! its reference (in three projections), the yaw of each vehicle, and each leader-follower
//! distance against `d`; and [`chart`], the line chart every other figure of the workspace is.
//! Drawn with the shared [`crate::svg`] helper.

use crate::fleet::Role;
use crate::runner::{Frame, Observer};
use crate::svg::{self, Panel};
use control::follower_target;

pub use crate::svg::Series;

const COLORS: [&str; 8] =
    ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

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
            paths.push((format!("{} reference", name(i)), c, true, self.reference[i].as_slice()));
            paths.push((name(i), c, false, self.pos[i].as_slice()));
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
            ("path3d.svg".into(), path_figure(&format!("{title}: path (top, front and side views)"), &paths)),
            ("yaw.svg".into(), chart(&format!("{title}: yaw"), "t [s]", "psi [rad]", &yaw)),
            (
                "distance.svg".into(),
                chart(&format!("{title}: leader-follower distance"), "t [s]", "distance [m]", &dist),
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

/// Size of a [`chart`]: the plot, then the legend column to its right.
const W: f64 = 860.0;
const H: f64 = 440.0;
const PLOT: Panel =
    Panel { left: 72.0, top: 36.0, width: 560.0, height: 340.0, x: (0.0, 1.0), y: (0.0, 1.0) };
/// One projection of the path figure (px, square) and the gap between two (room for the
/// next one's tick labels and axis label).
const VIEW: f64 = 300.0;
const VIEW_GAP: f64 = 84.0;

/// A figure's height: the plot's, or the legend's when it is longer.
fn height(plot_bottom: f64, top: f64, entries: usize) -> f64 {
    (plot_bottom + 56.0).max(top + 16.0 + svg::LEGEND_ROW * entries as f64)
}

/// The path of every vehicle and its reference in three projections (x-y, x-z, y-z), each
/// with its own axes in metres; x-y at one scale on both axes, as a map.
fn path_figure(title: &str, paths: &[(String, &'static str, bool, &[[f64; 3]])]) -> String {
    let views =
        [(0, 1, "x [m]", "y [m]", true), (0, 2, "x [m]", "z [m]", false), (1, 2, "y [m]", "z [m]", false)];
    let left = PLOT.left;
    let legend_x = left + 3.0 * VIEW + 2.0 * VIEW_GAP + 24.0;
    let width = legend_x + 200.0;
    let h = height(PLOT.top + VIEW, PLOT.top, paths.len());
    let mut out = svg::open(width, h, title);
    for (k, (a, b, xl, yl, equal)) in views.into_iter().enumerate() {
        let series: Vec<Series> = paths
            .iter()
            .map(|(name, color, dashed, p)| Series {
                name: name.clone(),
                color,
                dashed: *dashed,
                points: p.iter().map(|q| (q[a], q[b])).collect(),
            })
            .collect();
        let panel = Panel::fit(left + k as f64 * (VIEW + VIEW_GAP), PLOT.top, VIEW, VIEW, &series, equal);
        panel.axes(&mut out, xl, yl);
        for s in &series {
            panel.draw(&mut out, s);
        }
    }
    let entries: Vec<Series> = paths
        .iter()
        .map(|(name, color, dashed, _)| Series {
            name: name.clone(),
            color,
            dashed: *dashed,
            points: Vec::new(),
        })
        .collect();
    svg::legend(&mut out, legend_x, PLOT.top, &entries);
    svg::close(&mut out);
    out
}

/// A line chart: labelled axes with units and ticks, the legend in a column beside the plot.
#[must_use]
pub fn chart(title: &str, x_label: &str, y_label: &str, series: &[Series]) -> String {
    drawn(title, x_label, y_label, series, false)
}

/// [`chart`] with one scale on both axes: a map view of positions.
#[must_use]
pub fn map(title: &str, x_label: &str, y_label: &str, series: &[Series]) -> String {
    drawn(title, x_label, y_label, series, true)
}

fn drawn(title: &str, x_label: &str, y_label: &str, series: &[Series], equal: bool) -> String {
    let panel = Panel::fit(PLOT.left, PLOT.top, PLOT.width, PLOT.height, series, equal);
    let legend_x = PLOT.left + PLOT.width + 24.0;
    let mut out = svg::open(W, height(PLOT.top + PLOT.height, PLOT.top, series.len()).max(H), title);
    panel.axes(&mut out, x_label, y_label);
    for s in series {
        panel.draw(&mut out, s);
    }
    svg::legend(&mut out, legend_x, PLOT.top, series);
    svg::close(&mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The x of every `<text>` whose content is `label`.
    fn text_x(svg: &str, label: &str) -> Vec<f64> {
        svg.split("<text x=\"")
            .skip(1)
            .filter(|t| {
                t.split_once('>').is_some_and(|(_, rest)| rest.starts_with(&format!("{label}</text>")))
            })
            .filter_map(|t| t.split('"').next()?.parse().ok())
            .collect()
    }

    #[test]
    fn chart_is_well_formed_with_labelled_ticked_axes_and_the_legend_off_the_data() {
        let s = Series {
            name: "a<b".into(),
            color: "#000",
            dashed: true,
            points: vec![(0.0, 1.0), (10.0, 2.0), (f64::NAN, 0.0)],
        };
        let svg = chart("t", "t [s]", "z [m]", &[s]);
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(!svg.contains("NaN"));
        assert!(!text_x(&svg, "t [s]").is_empty() && svg.contains(">z [m]</text>"), "axis labels");
        for tick in ["0", "2", "4", "6", "8", "10", "1.2", "1.8"] {
            assert!(!text_x(&svg, tick).is_empty(), "tick {tick}");
        }
        let legend = text_x(&svg, "a&lt;b");
        assert_eq!(legend.len(), 1);
        assert!(legend[0] > PLOT.left + PLOT.width, "the legend is right of the plot: {legend:?}");
    }

    #[test]
    fn the_path_is_three_projections_with_metre_axes() {
        let helix: Vec<[f64; 3]> =
            (0..100).map(|i| f64::from(i) * 0.1).map(|t| [t.cos(), t.sin(), t]).collect();
        let svg = path_figure("p", &[("leader".into(), "#000", false, &helix)]);
        assert_eq!(text_x(&svg, "x [m]").len(), 2, "x-y and x-z");
        assert_eq!(text_x(&svg, "y [m]").len(), 2, "x-y's vertical label and y-z's horizontal one");
        assert_eq!(svg.matches(">z [m]</text>").count(), 2, "x-z and y-z");
        assert_eq!(svg.matches("<path ").count(), 3);
        let legend = text_x(&svg, "leader");
        assert!(legend.len() == 1 && legend[0] > PLOT.left + 3.0 * VIEW + 2.0 * VIEW_GAP, "{legend:?}");
    }
}
