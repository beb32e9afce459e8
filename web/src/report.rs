//! The report of a finished mission: the coordinator's final metrics, the live metrics, and
//! SVG figures drawn with [`sim::figures::chart`] from the telemetry this service recorded.

use sim::figures::{chart, map, Series};
use sim::scenario::Scenario;
use sim::svg::length_unit;
use wire::Role;

use crate::api::body::{Figure, Report};
use crate::api::catalog::reference_path;
use crate::telemetry::MissionHistory;

const COLORS: [&str; 10] = [
    "#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22",
    "#7f7f7f",
];

fn name(id: u32, role: Role) -> String {
    match role {
        Role::Leader => format!("agent {id} (leader)"),
        _ => format!("agent {id}"),
    }
}

/// Builds the report; `scenario` (when known) adds the reference path.
#[must_use]
pub fn build(history: &MissionHistory, scenario: Option<&Scenario>) -> Report {
    let mut top = Vec::new();
    let mut side = Vec::new();
    let mut distance = Vec::new();
    let mut error = Vec::new();
    let end_s =
        history.agents.iter().filter_map(|(_, h)| h.samples.last()).map(|s| s.t_s).fold(0.0, f64::max);
    if let Some(s) = scenario {
        let r = reference_path(s, end_s.min(s.duration_s), 0.1);
        top.push(Series {
            name: "reference".into(),
            color: "#000000",
            dashed: true,
            points: r.iter().map(|p| (p[0], p[1])).collect(),
        });
        side.push(Series {
            name: "reference z".into(),
            color: "#000000",
            dashed: true,
            points: r.iter().enumerate().map(|(i, p)| (i as f64 * 0.1, p[2])).collect(),
        });
    }
    for (i, (id, h)) in history.agents.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let label = name(id.0, h.role);
        top.push(Series {
            name: label.clone(),
            color,
            dashed: false,
            points: h.samples.iter().map(|s| (s.p_m[0], s.p_m[1])).collect(),
        });
        side.push(Series {
            name: label.clone(),
            color,
            dashed: false,
            points: h.samples.iter().map(|s| (s.t_s, s.p_m[2])).collect(),
        });
        let d: Vec<(f64, f64)> =
            h.samples.iter().filter_map(|s| s.leader_distance_m.map(|d| (s.t_s, d))).collect();
        if !d.is_empty() {
            distance.push(Series { name: label.clone(), color, dashed: false, points: d });
        }
        let e: Vec<(f64, f64)> =
            h.samples.iter().filter_map(|s| s.formation_error_m.map(|e| (s.t_s, e))).collect();
        if !e.is_empty() {
            error.push(Series { name: label, color, dashed: false, points: e });
        }
    }
    // Millimetres when every error is under 10 cm, so that the ticks do not all read 0.
    let largest = error.iter().flat_map(|s| &s.points).map(|p| p.1.abs()).fold(0.0, f64::max);
    let (k, unit) = length_unit(largest);
    for s in &mut error {
        s.points.iter_mut().for_each(|p| p.1 *= k);
    }
    let error_label = format!("error [{unit}]");
    let m = history.snapshot.id;
    let figures = vec![
        Figure {
            name: "top.svg".into(),
            svg: map(&format!("mission {m}: top view"), "x [m]", "y [m]", &top),
        },
        Figure {
            name: "altitude.svg".into(),
            svg: chart(&format!("mission {m}: altitude"), "t [s]", "z [m]", &side),
        },
        Figure {
            name: "distance.svg".into(),
            svg: chart(&format!("mission {m}: leader-follower distance"), "t [s]", "distance [m]", &distance),
        },
        Figure {
            name: "formation_error.svg".into(),
            svg: chart(&format!("mission {m}: formation error"), "t [s]", &error_label, &error),
        },
    ];
    Report {
        mission: m,
        lifecycle: history.snapshot.lifecycle.map(str::to_string),
        metrics: history.snapshot.final_metrics.clone(),
        live: history.snapshot.live,
        figures,
    }
}
