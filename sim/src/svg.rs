//! The one SVG plotting helper every figure of the workspace uses (study, sim, campaign,
//! sweeps, the web report): nice tick steps, a [`Panel`] that maps data to pixels and draws
//! its frame, grid, ticks and labelled axes, and a legend drawn beside the data, never on it.
//! Written by hand (a few hundred bytes of SVG per series) to keep the build small
//! (docs/DECISIONS.md).

use std::fmt::Write as _;

/// One line of a figure.
pub struct Series {
    pub name: String,
    pub color: &'static str,
    pub dashed: bool,
    pub points: Vec<(f64, f64)>,
}

/// Ticks an axis aims for; [`nice_step`] lands between about half and twice this.
pub const TICKS: usize = 6;
/// Height of one legend entry (px).
pub const LEGEND_ROW: f64 = 16.0;

/// A step of 1, 2 or 5 times a power of ten that cuts `span` into about `target` parts.
#[must_use]
pub fn nice_step(span: f64, target: usize) -> f64 {
    if !(span.is_finite() && span > 0.0) {
        return 1.0;
    }
    let raw = span / target.max(1) as f64;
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

/// The multiples of `step` within `[lo, hi]`, computed as `i * step` (no accumulated error).
#[must_use]
pub fn ticks(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite() && step > 0.0) || hi < lo {
        return Vec::new();
    }
    let (first, last) = ((lo / step - 1e-9).ceil() as i64, (hi / step + 1e-9).floor() as i64);
    (first..=last).map(|i| i as f64 * step).collect()
}

/// A tick's text: as many decimals as `step` needs, never `-0`.
#[must_use]
pub fn tick_label(value: f64, step: f64) -> String {
    // The tolerance keeps a step of 0.00999... (10^-2 from `powf`) at two decimals.
    let magnitude = (-step.log10() - 1e-6).ceil().max(0.0) as usize;
    let decimals = if step >= 1.0 { 0 } else { magnitude + usize::from(is_quarter(step)) };
    let s = format!("{value:.decimals$}");
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        "0".into()
    } else {
        s
    }
}

/// A step like 0.25 or 0.025 needs one decimal more than its magnitude says (never produced
/// by [`nice_step`], but a caller may pass one).
fn is_quarter(step: f64) -> bool {
    let mag = 10f64.powf(step.log10().floor());
    ((step / mag) * 10.0).round() % 10.0 != 0.0
}

/// The unit to show lengths in whose largest magnitude is `max_abs_m`: millimetres below
/// 0.1 m (so that small formation errors do not tick `0`, `0`, `0`), else metres. Returns the
/// factor from metres and the unit's name.
#[must_use]
pub fn length_unit(max_abs_m: f64) -> (f64, &'static str) {
    if max_abs_m.is_finite() && max_abs_m < 0.1 {
        (1000.0, "mm")
    } else {
        (1.0, "m")
    }
}

/// `&`, `<`, `>` as entities.
#[must_use]
pub fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// The opening of a figure `width` x `height` px with its title, on white.
#[must_use]
pub fn open(width: f64, height: f64, title: &str) -> String {
    let mut svg = String::new();
    let _ = write!(svg, r##"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" "##);
    let _ = write!(svg, r##"viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="12">"##);
    let _ = write!(svg, r##"<rect width="100%" height="100%" fill="white"/>"##);
    let _ = write!(
        svg,
        r##"<text x="{}" y="20" text-anchor="middle" font-size="14">{}</text>"##,
        width / 2.0,
        escape(title)
    );
    svg
}

/// The end of a figure.
pub fn close(svg: &mut String) {
    svg.push_str("</svg>\n");
}

/// A plot area: its pixel rectangle and the data ranges it shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Panel {
    pub left: f64,
    pub top: f64,
    pub width: f64,
    pub height: f64,
    pub x: (f64, f64),
    pub y: (f64, f64),
}

fn padded((a, b): (f64, f64)) -> (f64, f64) {
    if !(a.is_finite() && b.is_finite()) {
        (0.0, 1.0)
    } else if (b - a).abs() < 1e-9 {
        (a - 0.5, b + 0.5)
    } else {
        (a - 0.04 * (b - a), b + 0.04 * (b - a))
    }
}

impl Panel {
    /// The panel at `(left, top)` of `width` x `height` px whose ranges hold every finite point
    /// of `series` (plus 4 %); with `equal`, one metre is as long on both axes (a map view).
    #[must_use]
    pub fn fit(left: f64, top: f64, width: f64, height: f64, series: &[Series], equal: bool) -> Self {
        let (mut x, mut y) = ((f64::INFINITY, f64::NEG_INFINITY), (f64::INFINITY, f64::NEG_INFINITY));
        for &(px, py) in series.iter().flat_map(|s| &s.points).filter(|(a, b)| a.is_finite() && b.is_finite())
        {
            x = (x.0.min(px), x.1.max(px));
            y = (y.0.min(py), y.1.max(py));
        }
        let (mut x, mut y) = (padded(x), padded(y));
        if equal {
            // Widen the range that has fewer metres per pixel around its centre.
            let (kx, ky) = ((x.1 - x.0) / width, (y.1 - y.0) / height);
            let widen = |r: (f64, f64), half: f64| ((r.0 + r.1) / 2.0 - half, (r.0 + r.1) / 2.0 + half);
            if kx > ky {
                y = widen(y, kx * height / 2.0);
            } else {
                x = widen(x, ky * width / 2.0);
            }
        }
        Self { left, top, width, height, x, y }
    }

    #[must_use]
    pub fn sx(&self, x: f64) -> f64 {
        self.left + (x - self.x.0) / (self.x.1 - self.x.0) * self.width
    }

    #[must_use]
    pub fn sy(&self, y: f64) -> f64 {
        self.top + self.height - (y - self.y.0) / (self.y.1 - self.y.0) * self.height
    }

    /// Frame, grid, tick marks with their values, and both axis labels (with units).
    pub fn axes(&self, svg: &mut String, x_label: &str, y_label: &str) {
        let (l, t, w, h) = (self.left, self.top, self.width, self.height);
        let (bottom, right) = (t + h, l + w);
        let step = nice_step(self.x.1 - self.x.0, TICKS);
        for x in ticks(self.x.0, self.x.1, step) {
            let _ = write!(
                svg,
                concat!(
                    r##"<line x1="{0:.1}" y1="{1}" x2="{0:.1}" y2="{2}" stroke="#eee"/>"##,
                    r##"<line x1="{0:.1}" y1="{2}" x2="{0:.1}" y2="{3}" stroke="#444"/>"##,
                    r##"<text x="{0:.1}" y="{4}" text-anchor="middle">{5}</text>"##,
                ),
                self.sx(x),
                t,
                bottom,
                bottom + 5.0,
                bottom + 18.0,
                tick_label(x, step)
            );
        }
        let step = nice_step(self.y.1 - self.y.0, TICKS);
        for y in ticks(self.y.0, self.y.1, step) {
            let _ = write!(
                svg,
                concat!(
                    r##"<line x1="{0}" y1="{1:.1}" x2="{2}" y2="{1:.1}" stroke="#eee"/>"##,
                    r##"<line x1="{3}" y1="{1:.1}" x2="{0}" y2="{1:.1}" stroke="#444"/>"##,
                    r##"<text x="{4}" y="{5:.1}" text-anchor="end">{6}</text>"##,
                ),
                l,
                self.sy(y),
                right,
                l - 5.0,
                l - 8.0,
                self.sy(y) + 4.0,
                tick_label(y, step)
            );
        }
        let _ =
            write!(svg, r##"<rect x="{l}" y="{t}" width="{w}" height="{h}" fill="none" stroke="#444"/>"##);
        let _ = write!(
            svg,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            l + w / 2.0,
            bottom + 36.0,
            escape(x_label)
        );
        let (yx, yy) = (l - 50.0, t + h / 2.0);
        let _ = write!(
            svg,
            r#"<text x="{yx}" y="{yy}" text-anchor="middle" transform="rotate(-90 {yx} {yy})">{}</text>"#,
            escape(y_label)
        );
    }

    /// One series as a path; points outside the finite numbers are left out.
    pub fn draw(&self, svg: &mut String, s: &Series) {
        let mut d = String::new();
        for (i, &(x, y)) in s.points.iter().filter(|(x, y)| x.is_finite() && y.is_finite()).enumerate() {
            let _ = write!(d, "{}{:.1},{:.1}", if i == 0 { "M" } else { " L" }, self.sx(x), self.sy(y));
        }
        let dash = if s.dashed { r#" stroke-dasharray="6 4""# } else { "" };
        let _ = write!(svg, r#"<path d="{d}" fill="none" stroke="{}" stroke-width="1.5"{dash}/>"#, s.color);
    }
}

/// The legend as a column at `(left, top)`: one sample line and name per series.
pub fn legend(svg: &mut String, left: f64, top: f64, series: &[Series]) {
    for (i, s) in series.iter().enumerate() {
        let y = top + 6.0 + LEGEND_ROW * i as f64;
        let dash = if s.dashed { r#" stroke-dasharray="6 4""# } else { "" };
        let _ = write!(
            svg,
            r#"<line x1="{left}" y1="{y}" x2="{}" y2="{y}" stroke="{}" stroke-width="2"{dash}/><text x="{}" y="{}">{}</text>"#,
            left + 24.0,
            s.color,
            left + 30.0,
            y + 4.0,
            escape(&s.name)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_are_one_two_or_five_times_a_power_of_ten() {
        for (span, step) in [(10.0, 2.0), (1.0, 0.2), (0.07, 0.01), (360.0, 50.0), (6.0, 1.0), (45.0, 10.0)] {
            assert!((nice_step(span, TICKS) - step).abs() < 1e-12, "span {span}: {}", nice_step(span, TICKS));
        }
        for span in [1e-4, 0.033, 1.7, 13.0, 999.0, 12345.0] {
            let step = nice_step(span, TICKS);
            let n = span / step;
            assert!((3.0..=12.0).contains(&n), "span {span}: {n} ticks of {step}");
        }
        assert_eq!(nice_step(0.0, TICKS), 1.0, "an empty span still has a step");
        assert_eq!(nice_step(f64::NAN, TICKS), 1.0);
    }

    #[test]
    fn ticks_are_exact_multiples_inside_the_range() {
        assert_eq!(ticks(0.0, 10.0, 2.0), [0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        assert_eq!(ticks(-0.15, 0.25, 0.1).len(), 4, "-0.1, 0, 0.1, 0.2");
        let t = ticks(0.0, 1.0, 0.1);
        assert_eq!(t.len(), 11);
        assert_eq!(t[3], 3.0 * 0.1, "no accumulated error");
        assert!(ticks(1.0, 0.0, 0.1).is_empty() && ticks(0.0, 1.0, 0.0).is_empty());
    }

    #[test]
    fn labels_have_the_decimals_of_the_step_and_no_negative_zero() {
        assert_eq!(tick_label(0.1 + 0.2, 0.1), "0.3");
        assert_eq!(tick_label(1000.0, 200.0), "1000");
        assert_eq!(tick_label(0.02, 0.01), "0.02");
        assert_eq!(tick_label(0.25, 0.25), "0.25");
        assert_eq!(tick_label(-1e-17, 0.1), "0");
        assert_eq!(tick_label(-0.5, 0.5), "-0.5");
    }

    #[test]
    fn lengths_under_ten_centimetres_are_millimetres() {
        assert_eq!(length_unit(0.004), (1000.0, "mm"));
        assert_eq!(length_unit(0.099), (1000.0, "mm"));
        assert_eq!(length_unit(0.1), (1.0, "m"));
        assert_eq!(length_unit(3.0), (1.0, "m"));
        assert_eq!(length_unit(f64::NAN), (1.0, "m"));
    }

    #[test]
    fn an_equal_panel_has_as_many_metres_per_pixel_on_both_axes() {
        let s =
            Series { name: "a".into(), color: "#000", dashed: false, points: vec![(0.0, 0.0), (10.0, 1.0)] };
        let p = Panel::fit(0.0, 0.0, 300.0, 200.0, &[s], true);
        let (kx, ky) = ((p.x.1 - p.x.0) / p.width, (p.y.1 - p.y.0) / p.height);
        assert!((kx - ky).abs() < 1e-12, "{kx} {ky}");
        assert!(p.x.0 <= 0.0 && p.x.1 >= 10.0 && p.y.0 <= 0.0 && p.y.1 >= 1.0, "{p:?}");
    }
}
