//! Hand-written SVG figures for the report: boxplot panels and line charts with bands.
//!
//! Plain string building, deterministic: coordinates are rounded to 0.1 px and printed
//! by Rust's shortest round-trip float formatting; no fonts beyond the generic
//! `sans-serif`; the SVG is meant to be inlined in HTML (no XML declaration, no
//! namespace needed there).

use std::fmt::Write;

use super::stats::Summary;

/// A colour-blind-safe palette (Okabe & Ito), cycled by treatment index.
const PALETTE: [&str; 8] = [
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#999933",
];

/// Colour of the `i`-th treatment.
pub fn colour(i: usize) -> &'static str {
    PALETTE[i % PALETTE.len()]
}

/// Escapes text for HTML and SVG content and attribute values.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            _ => o.push(c),
        }
    }
    o
}

/// A coordinate, rounded to 0.1 px.
fn c(x: f64) -> String {
    let r = (x * 10.0).round() / 10.0;
    if r == 0.0 { "0".into() } else { format!("{r}") }
}

/// An axis: its range and tick values.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Tick values, ascending, from `lo` to `hi`.
    pub ticks: Vec<f64>,
    /// Decimals to print tick labels with.
    pub decimals: usize,
}

impl Axis {
    /// Maps `v` to the pixel range `[r0, r1]`.
    pub fn map(&self, v: f64, r0: f64, r1: f64) -> f64 {
        r0 + (v - self.lo) / (self.hi - self.lo) * (r1 - r0)
    }

    /// A tick label.
    pub fn label(&self, v: f64) -> String {
        let s = format!("{v:.*}", self.decimals);
        if s.starts_with('-') && s[1..].chars().all(|ch| ch == '0' || ch == '.') {
            s[1..].to_string()
        } else {
            s
        }
    }
}

/// An axis covering `[lo, hi]` with about `target` ticks at 1, 2 or 5 times a power of
/// ten (whole numbers when `integer`).
pub fn nice_axis(lo: f64, hi: f64, target: usize, integer: bool) -> Axis {
    let (mut lo, mut hi) = if lo.is_finite() && hi.is_finite() && lo <= hi {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    if hi - lo < 1e-12 {
        let pad = if integer {
            1.0
        } else {
            (lo.abs() * 0.1).max(0.01)
        };
        lo -= pad;
        hi += pad;
    }
    // The smallest step of 1, 2 or 5 times a power of ten giving at most target + 1
    // intervals.
    let span = hi - lo;
    let mag = pow10(floor_log10(span / target.max(1) as f64) - 1);
    let mut step = mag;
    'find: for m in [1.0, 10.0, 100.0, 1000.0] {
        for f in [1.0, 2.0, 5.0] {
            step = mag * m * f;
            if span / step <= target as f64 + 1.0 {
                break 'find;
            }
        }
    }
    if integer {
        step = step.round().max(1.0);
    }
    let k0 = (lo / step + 1e-9).floor() as i64;
    let k1 = (hi / step - 1e-9).ceil() as i64;
    let ticks: Vec<f64> = (k0..=k1).map(|k| k as f64 * step).collect();
    let decimals = if step >= 1.0 {
        0
    } else {
        // ⌈−log10(step) − 1e-9⌉: the fewest decimals d with step·10^d ≥ 10^(−1e-9).
        (0..=330usize)
            .find(|&d| step * pow10(d as i32) >= 1.0 - 2.302_585_1e-9)
            .unwrap_or(330)
    };
    Axis {
        lo: k0 as f64 * step,
        hi: k1 as f64 * step,
        ticks,
        decimals,
    }
}

/// 10^k for an integer k, without the platform's `powf`: exact for 0 ≤ k ≤ 22, the
/// correctly rounded reciprocal of an exact power for −22 ≤ k < 0 (as `powf` gives them).
fn pow10(k: i32) -> f64 {
    let mut p = 1.0f64;
    for _ in 0..k.unsigned_abs() {
        p *= 10.0;
    }
    if k < 0 { 1.0 / p } else { p }
}

/// `log10(x).floor()` for a finite x > 0, without the platform's `log10`: the integer e
/// with 10^e ≤ x < 10^(e+1), except that x just below 10^n counts as 10^n where a
/// correctly rounded log10 rounds to n (within ln 10 · (n − the float below n)/2
/// relative, n ≠ 0; e.g.
/// 0.3/3 = 0.09999999999999999 gives −1, as the platform does). 0 for anything else.
fn floor_log10(x: f64) -> i32 {
    if !(x.is_finite() && x > 0.0) {
        return 0;
    }
    let reaches = |n: i32| {
        let slack = if n == 0 {
            0.0
        } else {
            // Half the gap from n to the float below it, in log10, as a relative distance.
            let n = n as f64;
            std::f64::consts::LN_10 * 0.5 * (n - n.next_down())
        };
        x / pow10(n) >= 1.0 - slack
    };
    let mut e = 0;
    while e > -330 && !reaches(e) {
        e -= 1;
    }
    while e < 330 && reaches(e + 1) {
        e += 1;
    }
    e
}

/// The y axis of data in `[lo, hi]`: padded by 4% of the range on each side (so that
/// nothing is drawn on the frame), from 0 when `from_zero`.
fn value_axis(lo: f64, hi: f64, from_zero: bool) -> Axis {
    if !(lo.is_finite() && hi.is_finite()) {
        return nice_axis(0.0, 1.0, 5, false);
    }
    let pad = (hi - lo) * 0.04;
    // Padding does not take non-negative data (fitness, counts) below zero.
    let lo = if from_zero || (lo >= 0.0 && lo - pad < 0.0) {
        lo.min(0.0)
    } else {
        lo - pad
    };
    nice_axis(lo, hi + pad, 5, false)
}

/// Left margin that fits the axis's tick labels and the rotated axis title.
fn label_margin(y: &Axis) -> f64 {
    let longest = y.ticks.iter().map(|&t| y.label(t).len()).max().unwrap_or(1);
    (32.0 + 6.6 * longest as f64).max(56.0)
}

/// One box of a boxplot panel.
#[derive(Clone, Debug)]
pub struct BoxItem {
    /// Category label (the treatment).
    pub name: String,
    /// Fill and stroke colour.
    pub colour: &'static str,
    /// The summary (`None`: no data; drawn as "no runs").
    pub summary: Option<Summary>,
    /// The sample size expected; a box with fewer values is labelled `n=…`.
    pub expected: usize,
    /// The values summarised, drawn each as a point when there are fewer than
    /// [`POINTS_BELOW`] (a box of so few says little on its own).
    pub values: Vec<f64>,
}

/// Boxes of fewer values than this also draw every value as a point.
pub const POINTS_BELOW: usize = 5;

/// One panel of boxes sharing the figure's y axis.
#[derive(Clone, Debug)]
pub struct BoxPanel {
    /// Panel title (e.g. "generation 20").
    pub title: String,
    /// Boxes, left to right.
    pub boxes: Vec<BoxItem>,
}

/// The geometry of a boxplot figure, shared by its panels.
struct BoxLayout {
    /// The shared y axis.
    y: Axis,
    /// Width of a panel.
    panel_w: f64,
    /// Left margin (tick labels and the y axis title).
    left: f64,
    /// Top margin (panel titles).
    top: f64,
    /// Gap between panels.
    gap: f64,
    /// Height of the plot area.
    plot_h: f64,
    /// Whether the box labels are rotated (some name is wider than a slot).
    rotate: bool,
    /// Figure width.
    width: f64,
    /// Figure height.
    height: f64,
}

impl BoxLayout {
    /// The layout of `panels`: slots of 46 px per box of the widest panel, a y axis over
    /// every summary's range, room below for the (possibly rotated) box labels.
    fn new(panels: &[BoxPanel]) -> BoxLayout {
        let n_box = panels
            .iter()
            .map(|p| p.boxes.len())
            .max()
            .unwrap_or(1)
            .max(1);
        let slot = 46.0;
        let panel_w = (slot * n_box as f64 + 20.0).max(170.0);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for s in panels
            .iter()
            .flat_map(|p| &p.boxes)
            .filter_map(|b| b.summary.as_ref())
        {
            lo = lo.min(s.min);
            hi = hi.max(s.max);
        }
        let y = value_axis(lo, hi, false);
        let (right, top, gap, plot_h) = (14.0, 30.0, 22.0, 260.0);
        let left = label_margin(&y);
        let longest = panels
            .iter()
            .flat_map(|p| &p.boxes)
            .map(|b| b.name.chars().count())
            .max()
            .unwrap_or(1);
        let rotate = longest as f64 * 6.6 > slot - 4.0;
        let bottom = if rotate {
            14.0 + longest as f64 * 5.2
        } else {
            30.0
        };
        let width = left
            + panels.len() as f64 * panel_w
            + (panels.len().saturating_sub(1)) as f64 * gap
            + right;
        let height = top + plot_h + bottom + 8.0;
        BoxLayout {
            y,
            panel_w,
            left,
            top,
            gap,
            plot_h,
            rotate,
            width,
            height,
        }
    }

    /// The pixel y of value `v`.
    fn my(&self, v: f64) -> f64 {
        self.y.map(v, self.top + self.plot_h, self.top)
    }
}

/// Panels of boxplots side by side with one y axis: Tukey boxes (quartiles, median,
/// whiskers to the last value within 1.5 IQR, outliers as circles).
pub fn boxplots(aria: &str, y_label: &str, panels: &[BoxPanel]) -> String {
    let l = BoxLayout::new(panels);
    let (top, plot_h) = (l.top, l.plot_h);
    let mut o = String::new();
    svg_open(&mut o, l.width, l.height, aria);
    let _ = writeln!(
        o,
        r#"<text x="14" y="{}" transform="rotate(-90 14 {})" text-anchor="middle" class="axis-label">{}</text>"#,
        c(top + plot_h / 2.0),
        c(top + plot_h / 2.0),
        esc(y_label)
    );
    for (pi, p) in panels.iter().enumerate() {
        let x0 = l.left + pi as f64 * (l.panel_w + l.gap);
        panel_frame(&mut o, &l, pi, p, x0);
        let inner = (l.panel_w - 20.0) / p.boxes.len().max(1) as f64;
        for (bi, b) in p.boxes.iter().enumerate() {
            let cx = x0 + 10.0 + inner * (bi as f64 + 0.5);
            let bw = (inner * 0.6).min(30.0);
            box_label(&mut o, &l, cx, &b.name);
            let Some(s) = &b.summary else {
                let _ = writeln!(
                    o,
                    r#"<text x="{}" y="{}" text-anchor="middle" class="note">no runs</text>"#,
                    c(cx),
                    c(top + plot_h / 2.0)
                );
                continue;
            };
            draw_box(&mut o, &l, cx, bw, b, s);
        }
    }
    o.push_str("</svg>\n");
    o
}

/// The frame of panel `pi` (left edge `x0`): its background, title and grid lines, and the
/// y axis's tick labels left of the first panel.
fn panel_frame(o: &mut String, l: &BoxLayout, pi: usize, p: &BoxPanel, x0: f64) {
    let (top, panel_w, plot_h) = (l.top, l.panel_w, l.plot_h);
    let _ = writeln!(
        o,
        r##"<rect x="{}" y="{}" width="{}" height="{}" fill="#fbfbfb" stroke="#bbb"/>"##,
        c(x0),
        c(top),
        c(panel_w),
        c(plot_h)
    );
    let _ = writeln!(
        o,
        r#"<text x="{}" y="{}" text-anchor="middle" class="panel-title">{}</text>"#,
        c(x0 + panel_w / 2.0),
        c(top - 9.0),
        esc(&p.title)
    );
    for &t in &l.y.ticks {
        let ty = l.my(t);
        let _ = writeln!(
            o,
            r##"<line x1="{}" x2="{}" y1="{}" y2="{}" stroke="#e3e3e3"/>"##,
            c(x0),
            c(x0 + panel_w),
            c(ty),
            c(ty)
        );
        if pi == 0 {
            let _ = writeln!(
                o,
                r#"<text x="{}" y="{}" text-anchor="end" class="tick">{}</text>"#,
                c(x0 - 6.0),
                c(ty + 4.0),
                l.y.label(t)
            );
        }
    }
}

/// The label `name` under the box centred at `cx`, rotated when the layout says so.
fn box_label(o: &mut String, l: &BoxLayout, cx: f64, name: &str) {
    let (top, plot_h) = (l.top, l.plot_h);
    if l.rotate {
        let ly = top + plot_h + 12.0;
        let _ = writeln!(
            o,
            r#"<text x="{}" y="{}" transform="rotate(-40 {} {})" text-anchor="end" class="tick">{}</text>"#,
            c(cx + 3.0),
            c(ly),
            c(cx + 3.0),
            c(ly),
            esc(name)
        );
    } else {
        let _ = writeln!(
            o,
            r#"<text x="{}" y="{}" text-anchor="middle" class="tick">{}</text>"#,
            c(cx),
            c(top + plot_h + 16.0),
            esc(name)
        );
    }
}

/// The box of `b` (summary `s`) centred at `cx`, `bw` wide: whiskers, box and median with
/// a tooltip, the outliers, every run as a dot when there are few, and `n=…` when runs
/// are missing.
fn draw_box(o: &mut String, l: &BoxLayout, cx: f64, bw: f64, b: &BoxItem, s: &Summary) {
    let m = |v: f64| l.my(v);
    let _ = writeln!(
        o,
        r##"<g stroke="{col}"><title>{name}: n={n}, median {med}, quartiles {q1} to {q3}, range {min} to {max}</title><line x1="{cx}" x2="{cx}" y1="{wl}" y2="{q1y}"/><line x1="{cx}" x2="{cx}" y1="{q3y}" y2="{wh}"/><line x1="{l4}" x2="{r4}" y1="{wl}" y2="{wl}"/><line x1="{l4}" x2="{r4}" y1="{wh}" y2="{wh}"/><rect x="{bx}" y="{q3y}" width="{bw}" height="{bh}" fill="{col}" fill-opacity="0.3"/><line x1="{bx}" x2="{br}" y1="{my}" y2="{my}" stroke="#222" stroke-width="2"/></g>"##,
        col = b.colour,
        name = esc(&b.name),
        n = s.n,
        med = fmt_num(s.median),
        q1 = fmt_num(s.q1),
        q3 = fmt_num(s.q3),
        min = fmt_num(s.min),
        max = fmt_num(s.max),
        cx = c(cx),
        wl = c(m(s.whisker_low)),
        wh = c(m(s.whisker_high)),
        q1y = c(m(s.q1)),
        q3y = c(m(s.q3)),
        l4 = c(cx - bw / 4.0),
        r4 = c(cx + bw / 4.0),
        bx = c(cx - bw / 2.0),
        br = c(cx + bw / 2.0),
        bw = c(bw),
        bh = c((m(s.q1) - m(s.q3)).max(0.0)),
        my = c(m(s.median)),
    );
    for &v in &s.outliers {
        let _ = writeln!(
            o,
            r#"<circle cx="{}" cy="{}" r="2.5" fill="none" stroke="{}"/>"#,
            c(cx),
            c(m(v)),
            b.colour
        );
    }
    if b.values.len() < POINTS_BELOW {
        // Every run as a dot, spread across the box in run order (no randomness).
        let k = b.values.len();
        for (j, &v) in b.values.iter().enumerate() {
            let dx = if k > 1 {
                (j as f64 / (k - 1) as f64 - 0.5) * bw * 0.6
            } else {
                0.0
            };
            let _ = writeln!(
                o,
                r##"<circle class="run" cx="{}" cy="{}" r="3" fill="{}" stroke="#222" stroke-width="0.5"><title>{}</title></circle>"##,
                c(cx + dx),
                c(m(v)),
                b.colour,
                fmt_num(v)
            );
        }
    }
    if s.n < b.expected {
        let _ = writeln!(
            o,
            r#"<text x="{}" y="{}" text-anchor="middle" class="note">n={}</text>"#,
            c(cx),
            c((m(s.whisker_high) - 5.0).max(l.top + 10.0)),
            s.n
        );
    }
}

/// One line of a line chart, with an optional band.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend label (empty: no legend entry).
    pub name: String,
    /// Stroke colour.
    pub colour: &'static str,
    /// `stroke-dasharray`, if dashed.
    pub dash: Option<&'static str>,
    /// (x, y) points, ascending in x.
    pub points: Vec<(f64, f64)>,
    /// (x, low, high) of a band drawn under the line (may be empty).
    pub band: Vec<(f64, f64, f64)>,
}

/// A line chart.
#[derive(Clone, Debug)]
pub struct LineChart {
    /// Accessible description.
    pub aria: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
    /// Vertical reference lines: x and label.
    pub vlines: Vec<(f64, String)>,
    /// x range (whole numbers on the axis).
    pub x_range: (f64, f64),
    /// Whether the y axis starts at 0.
    pub y_from_zero: bool,
}

/// The geometry of a line chart.
struct ChartLayout {
    /// The x axis (the data range, ticks inside it).
    x: Axis,
    /// The y axis.
    y: Axis,
    /// Top margin.
    top: f64,
    /// Width of the plot area.
    plot_w: f64,
    /// Height of the plot area.
    plot_h: f64,
    /// Left, right, bottom and top edges of the plot area (pixels).
    x0: f64,
    /// See `x0`.
    x1: f64,
    /// See `x0`.
    y0: f64,
    /// See `x0`.
    y1: f64,
    /// Figure width.
    width: f64,
    /// Figure height.
    height: f64,
}

impl ChartLayout {
    /// The layout of `ch`: a y axis over every point and band, the x axis over its range,
    /// a legend column at the right.
    fn new(ch: &LineChart) -> ChartLayout {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for s in &ch.series {
            for &(_, v) in &s.points {
                lo = lo.min(v);
                hi = hi.max(v);
            }
            for &(_, a, b) in &s.band {
                lo = lo.min(a);
                hi = hi.max(b);
            }
        }
        let y = value_axis(lo, hi, ch.y_from_zero);
        let (right, top, bottom, plot_w, plot_h) = (190.0, 16.0, 46.0, 560.0, 280.0);
        let left = label_margin(&y);
        let width = left + plot_w + right;
        let height = top + plot_h + bottom;
        let (xa, xb) = ch.x_range;
        let mut x = nice_axis(xa, xb, 8, true);
        if xb > xa {
            // Keep the data range; ticks inside it.
            x.ticks.retain(|&t| t >= xa && t <= xb);
            x.lo = xa;
            x.hi = xb;
        }
        let (x0, x1, y0, y1) = (left, left + plot_w, top + plot_h, top);
        ChartLayout {
            x,
            y,
            top,
            plot_w,
            plot_h,
            x0,
            x1,
            y0,
            y1,
            width,
            height,
        }
    }

    /// The pixel x of value `v`.
    fn mx(&self, v: f64) -> f64 {
        self.x.map(v, self.x0, self.x1)
    }

    /// The pixel y of value `v`.
    fn my(&self, v: f64) -> f64 {
        self.y.map(v, self.y0, self.y1)
    }
}

/// Draws a line chart: bands, lines, markers (when there are few points), a legend at the
/// right.
pub fn line_chart(ch: &LineChart) -> String {
    let l = ChartLayout::new(ch);
    let mut o = String::new();
    svg_open(&mut o, l.width, l.height, &ch.aria);
    chart_axes(&mut o, &l);
    chart_vlines(&mut o, &l, &ch.vlines);
    let _ = writeln!(
        o,
        r#"<text x="{}" y="{}" text-anchor="middle" class="axis-label">{}</text><text x="14" y="{}" transform="rotate(-90 14 {})" text-anchor="middle" class="axis-label">{}</text>"#,
        c(l.x0 + l.plot_w / 2.0),
        c(l.y0 + 36.0),
        esc(&ch.x_label),
        c(l.top + l.plot_h / 2.0),
        c(l.top + l.plot_h / 2.0),
        esc(&ch.y_label)
    );
    for s in &ch.series {
        chart_band(&mut o, &l, s);
    }
    for s in &ch.series {
        chart_line(&mut o, &l, s);
    }
    chart_legend(&mut o, &l, &ch.series);
    o.push_str("</svg>\n");
    o
}

/// The plot area's background, and the y and x axes' grid lines, ticks and labels.
fn chart_axes(o: &mut String, l: &ChartLayout) {
    let (x0, x1, y0, y1) = (l.x0, l.x1, l.y0, l.y1);
    let _ = writeln!(
        o,
        r##"<rect x="{}" y="{}" width="{}" height="{}" fill="#fbfbfb" stroke="#bbb"/>"##,
        c(x0),
        c(y1),
        c(l.plot_w),
        c(l.plot_h)
    );
    for &t in &l.y.ticks {
        let ty = l.my(t);
        let _ = writeln!(
            o,
            r##"<line x1="{}" x2="{}" y1="{}" y2="{}" stroke="#e3e3e3"/><text x="{}" y="{}" text-anchor="end" class="tick">{}</text>"##,
            c(x0),
            c(x1),
            c(ty),
            c(ty),
            c(x0 - 6.0),
            c(ty + 4.0),
            l.y.label(t)
        );
    }
    for &t in &l.x.ticks {
        let tx = l.mx(t);
        let _ = writeln!(
            o,
            r##"<line x1="{}" x2="{}" y1="{}" y2="{}" stroke="#888"/><text x="{}" y="{}" text-anchor="middle" class="tick">{}</text>"##,
            c(tx),
            c(tx),
            c(y0),
            c(y0 + 4.0),
            c(tx),
            c(y0 + 17.0),
            l.x.label(t)
        );
    }
}

/// The dashed vertical reference lines with their labels.
fn chart_vlines(o: &mut String, l: &ChartLayout, vlines: &[(f64, String)]) {
    for (vx, label) in vlines {
        let tx = l.mx(*vx);
        // Labels near the right edge go left of their line.
        let (anchor, lx) = if tx > l.x1 - 30.0 {
            ("end", tx - 3.0)
        } else {
            ("start", tx + 3.0)
        };
        let _ = writeln!(
            o,
            r##"<line x1="{}" x2="{}" y1="{}" y2="{}" stroke="#999" stroke-dasharray="3 3"/><text x="{}" y="{}" text-anchor="{anchor}" class="note">{}</text>"##,
            c(tx),
            c(tx),
            c(l.y0),
            c(l.y1),
            c(lx),
            c(l.y1 + 11.0),
            esc(label)
        );
    }
}

/// The band of series `s`, a polygon (when it has at least two points).
fn chart_band(o: &mut String, l: &ChartLayout, s: &Series) {
    if s.band.len() >= 2 {
        let mut pts: Vec<String> = s
            .band
            .iter()
            .map(|&(bx, a, _)| format!("{},{}", c(l.mx(bx)), c(l.my(a))))
            .collect();
        pts.extend(
            s.band
                .iter()
                .rev()
                .map(|&(bx, _, b)| format!("{},{}", c(l.mx(bx)), c(l.my(b)))),
        );
        let _ = writeln!(
            o,
            r#"<polygon points="{}" fill="{}" fill-opacity="0.16" stroke="none"/>"#,
            pts.join(" "),
            s.colour
        );
    }
}

/// The `stroke-dasharray` attribute of series `s` (with its leading space), or nothing.
fn dash_attr(s: &Series) -> String {
    s.dash
        .map(|d| format!(r#" stroke-dasharray="{d}""#))
        .unwrap_or_default()
}

/// The line of series `s`, with a marker at each point when there are at most 25.
fn chart_line(o: &mut String, l: &ChartLayout, s: &Series) {
    let dash = dash_attr(s);
    let pts: Vec<String> = s
        .points
        .iter()
        .map(|&(px, py)| format!("{},{}", c(l.mx(px)), c(l.my(py))))
        .collect();
    let _ = writeln!(
        o,
        r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="2"{dash}><title>{}</title></polyline>"#,
        pts.join(" "),
        s.colour,
        esc(&s.name)
    );
    if s.points.len() <= 25 {
        for &(px, py) in &s.points {
            let _ = writeln!(
                o,
                r#"<circle cx="{}" cy="{}" r="2.6" fill="{}"/>"#,
                c(l.mx(px)),
                c(l.my(py)),
                s.colour
            );
        }
    }
}

/// The legend right of the plot area: a line sample and the name of each series.
fn chart_legend(o: &mut String, l: &ChartLayout, series: &[Series]) {
    // A series without a name (a further run of a treatment already named) has no entry.
    for (i, s) in series.iter().filter(|s| !s.name.is_empty()).enumerate() {
        let ly = l.top + 12.0 + i as f64 * 19.0;
        let lx = l.x1 + 14.0;
        let dash = dash_attr(s);
        let _ = writeln!(
            o,
            r#"<line x1="{}" x2="{}" y1="{}" y2="{}" stroke="{}" stroke-width="2.5"{dash}/><text x="{}" y="{}" class="legend">{}</text>"#,
            c(lx),
            c(lx + 26.0),
            c(ly),
            c(ly),
            s.colour,
            c(lx + 32.0),
            c(ly + 4.0),
            esc(&s.name)
        );
    }
}

/// The style rules of the figures' text classes (`tick`, `note`, `panel-title`,
/// `axis-label`, `legend`): part of the report page's style sheet, and embedded by
/// [`standalone`] in SVG files.
pub const SVG_CSS: &str = "svg .tick { font-size: 11px; fill: #333; }
svg .note { font-size: 10px; fill: #666; }
svg .panel-title { font-size: 12px; font-weight: bold; fill: #222; }
svg .axis-label { font-size: 12px; fill: #222; }
svg .legend { font-size: 12px; fill: #222; }
";

/// A figure of this module as a standalone SVG file: the XML namespace added to its `<svg>`
/// element and [`SVG_CSS`] embedded, so that it renders alone (in a browser, or as an image
/// of a Markdown page) as it does inside the report page.
pub fn standalone(svg: &str) -> String {
    let body = svg.strip_prefix("<svg ").unwrap_or(svg);
    // The opening tag ends at the first `">`: attribute values escape `"`.
    let (open, rest) = body
        .split_once("\">")
        .map(|(a, b)| (format!("{a}\""), b))
        .unwrap_or((body.to_string(), ""));
    format!("<svg xmlns=\"http://www.w3.org/2000/svg\" {open}>\n<style>\n{SVG_CSS}</style>{rest}")
}

fn svg_open(o: &mut String, width: f64, height: f64, aria: &str) {
    let _ = writeln!(
        o,
        r#"<svg viewBox="0 0 {w} {h}" width="{w}" height="{h}" role="img" aria-label="{}" font-family="sans-serif" font-size="12">"#,
        esc(aria),
        w = c(width),
        h = c(height)
    );
}

/// The fill of a heatmap cell of value `v` in [-1, 1]: white at 0, blue towards 1, red
/// towards -1, light grey when undefined.
fn heat_fill(v: Option<f64>) -> String {
    match v {
        None => "#e0e0e0".into(),
        Some(v) => {
            let t = v.clamp(-1.0, 1.0);
            let (r, g, b) = if t >= 0.0 {
                (
                    255.0 - t * (255.0 - 33.0),
                    255.0 - t * (255.0 - 102.0),
                    255.0 - t * (255.0 - 172.0),
                )
            } else {
                let t = -t;
                (
                    255.0 - t * (255.0 - 178.0),
                    255.0 - t * (255.0 - 24.0),
                    255.0 - t * (255.0 - 43.0),
                )
            };
            format!(
                "#{:02x}{:02x}{:02x}",
                r.round() as u8,
                g.round() as u8,
                b.round() as u8
            )
        }
    }
}

/// Draws a square heatmap: `labels` on both axes (rows top to bottom, columns left to
/// right, their labels rotated), `values[row][col]` in [-1, 1] coloured by [`heat_fill`]
/// with the value printed (two decimals; `–` when undefined).
pub fn heatmap(aria: &str, labels: &[String], values: &[Vec<Option<f64>>]) -> String {
    let n = labels.len();
    let cell = 44.0;
    let longest = labels.iter().map(|l| l.chars().count()).max().unwrap_or(1) as f64;
    let left = 12.0 + longest * 6.6;
    let top = 12.0 + longest * 6.6 * 0.71;
    // The column labels, rotated, reach right of the last column as far as above it.
    let width = left + n as f64 * cell + (top - 12.0) + 12.0;
    let height = top + n as f64 * cell + 12.0;
    let mut o = String::new();
    svg_open(&mut o, width, height, aria);
    for (i, l) in labels.iter().enumerate() {
        let y = top + (i as f64 + 0.5) * cell;
        let _ = writeln!(
            o,
            r#"<text x="{}" y="{}" text-anchor="end" dominant-baseline="middle" class="tick">{}</text>"#,
            c(left - 6.0),
            c(y),
            esc(l)
        );
        let x = left + (i as f64 + 0.5) * cell;
        let _ = writeln!(
            o,
            r#"<text x="{x}" y="{y}" transform="rotate(-45 {x} {y})" text-anchor="start" class="tick">{}</text>"#,
            esc(l),
            x = c(x),
            y = c(top - 6.0)
        );
    }
    for (i, row) in values.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            let (x, y) = (left + j as f64 * cell, top + i as f64 * cell);
            let text = v.map(|v| format!("{v:.2}")).unwrap_or_else(|| "–".into());
            let ink = if v.is_some_and(|v| v.abs() > 0.6) {
                "#fff"
            } else {
                "#222"
            };
            let _ = writeln!(
                o,
                r##"<rect x="{}" y="{}" width="{w}" height="{w}" fill="{}" stroke="#fff"><title>{} × {}: {}</title></rect>"##,
                c(x),
                c(y),
                heat_fill(*v),
                esc(&labels[i]),
                esc(&labels[j]),
                text,
                w = c(cell)
            );
            let _ = writeln!(
                o,
                r#"<text x="{}" y="{}" text-anchor="middle" dominant-baseline="middle" fill="{ink}">{text}</text>"#,
                c(x + cell / 2.0),
                c(y + cell / 2.0)
            );
        }
    }
    o.push_str("</svg>\n");
    o
}

/// A number for tables and tooltips: 4 significant decimals, scientific below 1e-4.
pub fn fmt_num(v: f64) -> String {
    if v.is_nan() {
        "–".into()
    } else if v != 0.0 && v.abs() < 1e-4 {
        format!("{v:.2e}")
    } else {
        format!("{v:.4}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tick helpers give what `powf` and `log10` gave.
    #[allow(clippy::disallowed_methods)] // compares with the platform on purpose
    #[test]
    fn powers_of_ten_without_the_platform() {
        for k in -22..=22 {
            assert_eq!(pow10(k), 10f64.powf(k as f64), "10^{k}");
        }
        let mut x = 1e-9f64;
        while x < 1e9 {
            let near = [x.next_down(), x.next_down().next_down(), x.next_up()];
            for v in [x, x * 0.3, x * 0.3 / 3.0, x * 0.7].into_iter().chain(near) {
                assert_eq!(floor_log10(v), v.log10().floor() as i32, "{v}");
            }
            x *= 10.0;
        }
    }

    #[test]
    fn nice_axes_cover_the_data_with_round_ticks() {
        let a = nice_axis(0.013, 0.87, 5, false);
        assert_eq!((a.lo, a.hi, a.decimals), (0.0, 1.0, 1));
        assert_eq!(a.ticks.len(), 6);
        let a = nice_axis(0.04, 0.04, 5, false);
        assert!(a.lo < 0.04 && a.hi > 0.04);
        let a = nice_axis(1.0, 3.0, 8, true);
        assert_eq!(a.ticks, [1.0, 2.0, 3.0]);
        assert_eq!(a.label(2.0), "2");
        let a = nice_axis(1.0, 250.0, 8, true);
        assert_eq!(a.ticks.first(), Some(&0.0));
        assert_eq!(a.ticks.last(), Some(&250.0));
        let a = nice_axis(f64::INFINITY, f64::NEG_INFINITY, 5, false);
        assert_eq!((a.lo, a.hi), (0.0, 1.0));
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(esc(r#"a<b & "c"'"#), "a&lt;b &amp; &quot;c&quot;&#39;");
    }
}
