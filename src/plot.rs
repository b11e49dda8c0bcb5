//! SVG figures of a mission and its trajectories, after the paper's
//! Figs 2-6: top view, altitude, states, controls, pairwise separation and
//! solver convergence.
//!
//! Every figure is rendered into a string with the plotters SVG backend
//! (text is emitted as `<text>` elements, so no font files are needed) and
//! then written to the output directory. Rendering is deterministic: the
//! same input gives byte-identical files.

use crate::CtpError;
use ctp_model::{Mission, Trajectory};
use ctp_solvers::IterRecord;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

/// What to plot.
pub struct PlotInput<'a> {
    /// The mission (obstacles, radars, targets, limits).
    pub mission: &'a Mission,
    /// One trajectory per vehicle (matched to vehicles by name for colours).
    pub trajectories: &'a [Trajectory],
    /// Iteration histories, one per backend: (backend name, records).
    pub histories: &'a [(String, Vec<IterRecord>)],
}

/// Sample points per trajectory (and per pair for the separation).
pub const SAMPLES: usize = 501;

/// Write every figure that applies to `input` into `dir` (created if
/// missing) and return the paths written, in this order: `top_view.svg`,
/// `altitude.svg`, `states.svg`, `controls.svg`, `separation.svg` (only
/// with two or more trajectories), `convergence.svg` (only with a
/// non-empty history).
pub fn write_plots(input: &PlotInput, dir: &Path) -> Result<Vec<PathBuf>, CtpError> {
    std::fs::create_dir_all(dir).map_err(|source| CtpError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let series = sample_all(input);
    let mut figures: Vec<(&str, Result<String, PlotErr>)> = vec![
        ("top_view.svg", top_view(input, &series)),
        ("altitude.svg", altitude(input, &series)),
        ("states.svg", states(input, &series)),
        ("controls.svg", controls(input, &series)),
    ];
    if input.trajectories.len() >= 2 {
        figures.push(("separation.svg", separation(input, &series)));
    }
    if input.histories.iter().any(|(_, h)| !h.is_empty()) {
        figures.push(("convergence.svg", convergence(input)));
    }
    let mut written = Vec::new();
    for (name, svg) in figures {
        let path = dir.join(name);
        let io = |source| CtpError::Io {
            path: path.display().to_string(),
            source,
        };
        let svg = svg.map_err(|e| io(std::io::Error::other(e.0)))?;
        std::fs::write(&path, svg).map_err(io)?;
        written.push(path);
    }
    Ok(written)
}

/// A plotters error as text.
struct PlotErr(String);

impl<E: std::error::Error> From<E> for PlotErr {
    fn from(e: E) -> Self {
        PlotErr(e.to_string())
    }
}

type Res<T> = Result<T, PlotErr>;
type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

const FONT: &str = "sans-serif";
const DEG: f64 = 180.0 / std::f64::consts::PI;

/// Vehicle colours (tab10 without red, which marks threats).
const PALETTE: [RGBColor; 9] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
    RGBColor(188, 189, 34),
    RGBColor(127, 127, 127),
];
const THREAT: RGBColor = RGBColor(214, 39, 40);
const ZONE: RGBColor = RGBColor(80, 80, 80);
const TARGET: RGBColor = RGBColor(170, 0, 60);
const LIMIT: RGBColor = RGBColor(60, 60, 60);
const GRID: RGBColor = RGBColor(225, 225, 225);

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// A font of `size` pixels (plotters writes `font-size = size / 1.24`).
fn font(size: f64) -> TextStyle<'static> {
    TextStyle::from((FONT, size * 1.24).into_font()).color(&BLACK)
}

fn font_at(size: f64, h: HPos, v: VPos) -> TextStyle<'static> {
    font(size).pos(Pos::new(h, v))
}

/// Rough text width in pixels (the naive layout of plotters).
fn text_width(s: &str, size: f64) -> i32 {
    (s.chars().count() as f64 * size * 0.56).round() as i32
}

// ---------------------------------------------------------------- samples

/// One trajectory sampled in true time; angles in degrees, lengths in m.
struct Series {
    name: String,
    color: RGBColor,
    duration: f64,
    t: Vec<f64>,
    pos: Vec<[f64; 3]>,
    v: Vec<f64>,
    gamma: Vec<f64>,
    psi: Vec<f64>,
    mu: Vec<f64>,
    n_x: Vec<f64>,
    n_h: Vec<f64>,
}

fn sample_all(input: &PlotInput) -> Vec<Series> {
    let g = input.mission.g;
    input
        .trajectories
        .iter()
        .enumerate()
        .map(|(i, tr)| {
            let j = input
                .mission
                .vehicles
                .iter()
                .position(|v| v.name == tr.name)
                .unwrap_or(i);
            let mut s = Series {
                name: tr.name.clone(),
                color: color(j),
                duration: tr.duration,
                t: Vec::with_capacity(SAMPLES),
                pos: Vec::with_capacity(SAMPLES),
                v: Vec::with_capacity(SAMPLES),
                gamma: Vec::with_capacity(SAMPLES),
                psi: Vec::with_capacity(SAMPLES),
                mu: Vec::with_capacity(SAMPLES),
                n_x: Vec::with_capacity(SAMPLES),
                n_h: Vec::with_capacity(SAMPLES),
            };
            for k in 0..SAMPLES {
                let tau = k as f64 / (SAMPLES - 1) as f64;
                let st = tr.state(tau, g);
                s.t.push(tau * tr.duration);
                s.pos.push(st.pos);
                s.v.push(st.v);
                s.gamma.push(st.gamma * DEG);
                s.psi.push(st.psi * DEG);
                s.mu.push(st.mu() * DEG);
                s.n_x.push(st.n_x);
                s.n_h.push(st.n_h());
            }
            s.psi = unwrap_deg(&s.psi);
            s
        })
        .collect()
}

/// Remove the 360-degree jumps of a heading sequence, then shift it so the
/// first finite value lies in (-180, 180].
fn unwrap_deg(a: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(a.len());
    let mut prev: Option<f64> = None;
    for &x in a {
        if !x.is_finite() {
            out.push(x);
            continue;
        }
        let y = match prev {
            Some(p) => x + 360.0 * ((p - x) / 360.0).round(),
            None => x,
        };
        out.push(y);
        prev = Some(y);
    }
    out
}

/// Split a polyline at non-finite points.
fn segments(pts: impl IntoIterator<Item = (f64, f64)>) -> Vec<Vec<(f64, f64)>> {
    let mut out = vec![Vec::new()];
    for p in pts {
        if p.0.is_finite() && p.1.is_finite() {
            out.last_mut().expect("non-empty").push(p);
        } else if !out.last().expect("non-empty").is_empty() {
            out.push(Vec::new());
        }
    }
    out.retain(|s| !s.is_empty());
    out
}

/// Drop points closer than `min_px` pixels to the last one kept (the first
/// and last are kept): plotters rounds SVG coordinates to whole pixels, and
/// sub-pixel steps turn smooth curves into staircases. `sx`, `sy` are
/// pixels per data unit.
fn thin(pts: &[(f64, f64)], sx: f64, sy: f64, min_px: f64) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(pts.len());
    for (i, &p) in pts.iter().enumerate() {
        let keep = match out.last() {
            None => true,
            Some(&q) => i + 1 == pts.len() || ((p.0 - q.0) * sx).hypot((p.1 - q.1) * sy) >= min_px,
        };
        if keep {
            out.push(p);
        }
    }
    out
}

/// Pixels per data unit of a chart's plotting area.
fn scale(dim: (u32, u32), x: (f64, f64), y: (f64, f64)) -> (f64, f64) {
    (
        dim.0 as f64 / (x.1 - x.0).abs().max(f64::MIN_POSITIVE),
        dim.1 as f64 / (y.1 - y.0).abs().max(f64::MIN_POSITIVE),
    )
}

/// Minimum pixel step between drawn curve points.
const MIN_PX: f64 = 2.5;

/// Finite min and max of values.
fn min_max(vals: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    vals.into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// A range padded by 5 % (at least `min_span` wide).
fn padded((lo, hi): (f64, f64), min_span: f64) -> (f64, f64) {
    let span = hi - lo;
    let (lo, hi) = if span < min_span {
        let c = 0.5 * (lo + hi);
        (c - 0.5 * min_span, c + 0.5 * min_span)
    } else {
        (lo, hi)
    };
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

// ---------------------------------------------------------------- legend

#[derive(Clone, Copy)]
enum Glyph {
    Line(RGBColor),
    Dashed(RGBColor),
    Threat,
    Zone,
    Radar,
    Target,
    Aar(RGBColor),
    Ip(RGBColor),
    Area,
}

struct Item {
    label: String,
    glyph: Glyph,
}

fn item(label: impl Into<String>, glyph: Glyph) -> Item {
    Item {
        label: label.into(),
        glyph,
    }
}

const GLYPH_W: i32 = 34;

/// Draw a legend glyph whose left edge is at (x, y centre) in pixels.
fn draw_glyph(area: &Area, g: Glyph, x: i32, y: i32) -> Res<()> {
    let c = (x + GLYPH_W / 2, y);
    match g {
        Glyph::Line(col) => {
            area.draw(&PathElement::new(
                vec![(x, y), (x + GLYPH_W, y)],
                col.stroke_width(3),
            ))?;
        }
        Glyph::Dashed(col) => {
            area.draw(&DashedPathElement::new(
                vec![(x, y), (x + GLYPH_W, y)],
                7,
                4,
                col.stroke_width(2),
            ))?;
        }
        Glyph::Threat => {
            area.draw(&Circle::new(c, 9, THREAT.mix(0.18).filled()))?;
            area.draw(&Circle::new(c, 9, THREAT.stroke_width(2)))?;
        }
        Glyph::Zone => {
            area.draw(&Circle::new(c, 9, ZONE.mix(0.10).filled()))?;
            for d in [-4, 0, 4] {
                let h = ((81 - d * d) as f64 / 2.0).sqrt() as i32;
                area.draw(&PathElement::new(
                    vec![
                        (c.0 + d - h + 1, c.1 + d + h - 1),
                        (c.0 + d + h - 1, c.1 + d - h + 1),
                    ],
                    ZONE.stroke_width(1),
                ))?;
            }
            area.draw(&Circle::new(c, 9, ZONE.stroke_width(2)))?;
        }
        Glyph::Radar => {
            area.draw(&TriangleMarker::new(c, 9, BLACK.filled()))?;
        }
        Glyph::Target => {
            area.draw(&Cross::new(c, 6, TARGET.stroke_width(3)))?;
        }
        Glyph::Aar(col) => {
            area.draw(&Rectangle::new(
                [(c.0 - 7, c.1 - 7), (c.0 + 7, c.1 + 7)],
                col.stroke_width(2),
            ))?;
        }
        Glyph::Ip(col) => {
            area.draw(&Circle::new(c, 6, col.filled()))?;
            area.draw(&Circle::new(c, 6, BLACK.stroke_width(1)))?;
        }
        Glyph::Area => {
            area.draw(&DashedPathElement::new(
                vec![
                    (c.0 - 9, c.1 - 7),
                    (c.0 + 9, c.1 - 7),
                    (c.0 + 9, c.1 + 7),
                    (c.0 - 9, c.1 + 7),
                    (c.0 - 9, c.1 - 7),
                ],
                4,
                3,
                BLACK.stroke_width(1),
            ))?;
        }
    }
    Ok(())
}

/// A legend laid out in rows of `row_h` pixels across `area`, centred.
fn legend_rows(area: &Area, items: &[Item], size: f64, row_h: i32) -> Res<()> {
    let (w, _) = area.dim_in_pixel();
    let w = w as i32;
    let widths: Vec<i32> = items
        .iter()
        .map(|it| GLYPH_W + 8 + text_width(&it.label, size) + 24)
        .collect();
    let mut rows: Vec<Vec<usize>> = vec![Vec::new()];
    let mut used = 0;
    for (i, &iw) in widths.iter().enumerate() {
        if used + iw > w - 20 && !rows.last().expect("row").is_empty() {
            rows.push(Vec::new());
            used = 0;
        }
        rows.last_mut().expect("row").push(i);
        used += iw;
    }
    for (r, row) in rows.iter().enumerate() {
        let total: i32 = row.iter().map(|&i| widths[i]).sum::<i32>() - 24;
        let mut x = (w - total) / 2;
        let y = row_h / 2 + r as i32 * row_h;
        for &i in row {
            draw_glyph(area, items[i].glyph, x, y)?;
            area.draw(&Text::new(
                items[i].label.clone(),
                (x + GLYPH_W + 8, y),
                font_at(size, HPos::Left, VPos::Center),
            ))?;
            x += widths[i];
        }
    }
    Ok(())
}

/// Rows a legend needs across `width` pixels.
fn legend_row_count(items: &[Item], size: f64, width: i32) -> i32 {
    let mut rows = 1;
    let mut used = 0;
    for it in items {
        let iw = GLYPH_W + 8 + text_width(&it.label, size) + 24;
        if used + iw > width - 20 && used > 0 {
            rows += 1;
            used = 0;
        }
        used += iw;
    }
    rows
}

/// Title, legend band and the remaining area of a figure.
fn frame<'a>(root: &Area<'a>, title: &str, items: &[Item]) -> Res<Area<'a>> {
    root.fill(&WHITE)?;
    let (w, _) = root.dim_in_pixel();
    let (head, rest) = root.split_vertically(48);
    head.draw(&Text::new(
        title.to_string(),
        (w as i32 / 2, 26),
        font_at(26.0, HPos::Center, VPos::Center),
    ))?;
    if items.is_empty() {
        return Ok(rest);
    }
    let row_h = 28;
    let rows = legend_row_count(items, 16.0, w as i32);
    let (band, body) = rest.split_vertically(rows * row_h + 6);
    legend_rows(&band, items, 16.0, row_h)?;
    Ok(body)
}

// ---------------------------------------------------------------- top view

/// Ground footprint radius of a hemisphere (0 when it does not reach h = 0).
fn footprint(center_h: f64, radius: f64) -> f64 {
    (radius * radius - center_h * center_h).max(0.0).sqrt()
}

fn top_view(input: &PlotInput, series: &[Series]) -> Res<String> {
    let m = input.mission;
    let km = 1e-3;
    let (w, h) = (1120u32, 1000u32);
    let legend_w = 300u32;
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w, h)).into_drawing_area();
        let body = frame(&root, &format!("{}: top view", m.name), &[])?;
        let (left, right) = body.split_horizontally(w - legend_w);

        // Bounds: the area, every obstacle and every trajectory, in km.
        let mut xs = vec![m.area[0][0], m.area[0][1]];
        let mut ys = vec![m.area[1][0], m.area[1][1]];
        for t in &m.threats {
            let r = footprint(t.center[2], t.radius);
            xs.extend([t.center[0] - r, t.center[0] + r]);
            ys.extend([t.center[1] - r, t.center[1] + r]);
        }
        for z in &m.no_fly_zones {
            xs.extend([z.center[0] - z.radius, z.center[0] + z.radius]);
            ys.extend([z.center[1] - z.radius, z.center[1] + z.radius]);
        }
        for (_, r) in &m.radars {
            xs.push(r.position[0]);
            ys.push(r.position[1]);
        }
        for v in &m.vehicles {
            xs.extend([v.ip[0], v.target[0], v.aar_center[0]]);
            ys.extend([v.ip[1], v.target[1], v.aar_center[1]]);
        }
        for s in series {
            xs.extend(s.pos.iter().map(|p| p[0]));
            ys.extend(s.pos.iter().map(|p| p[1]));
        }
        let bx = min_max(xs.iter().map(|x| x * km)).unwrap_or((0.0, 1.0));
        let by = min_max(ys.iter().map(|y| y * km)).unwrap_or((0.0, 1.0));
        let pad = 0.03 * (bx.1 - bx.0).max(by.1 - by.0).max(1.0);
        let (mut x0, mut x1) = (bx.0 - pad, bx.1 + pad);
        let (mut y0, mut y1) = (by.0 - pad, by.1 + pad);

        // Equal aspect ratio: widen the range of the looser axis.
        let builder = |xr: std::ops::Range<f64>, yr: std::ops::Range<f64>| {
            ChartBuilder::on(&left)
                .margin(12)
                .margin_right(24)
                .x_label_area_size(50)
                .y_label_area_size(64)
                .build_cartesian_2d(xr, yr)
        };
        let (pw, ph) = builder(0.0..1.0, 0.0..1.0)?.plotting_area().dim_in_pixel();
        let px_per_km = (pw as f64 / (x1 - x0)).min(ph as f64 / (y1 - y0));
        let (wx, wy) = (pw as f64 / px_per_km, ph as f64 / px_per_km);
        let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        (x0, x1) = (cx - 0.5 * wx, cx + 0.5 * wx);
        (y0, y1) = (cy - 0.5 * wy, cy + 0.5 * wy);
        let mut chart = builder(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc("x (km, east)")
            .y_desc("y (km, north)")
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .axis_desc_style(font(18.0))
            .label_style(font(14.0))
            .bold_line_style(GRID)
            .light_line_style(WHITE)
            .draw()?;
        let pa = chart.plotting_area();
        let rpx = |r: f64| (r * km * px_per_km).round().max(1.0) as i32;

        // Mission area.
        let [[ax0, ax1], [ay0, ay1]] = m.area;
        pa.draw(&DashedPathElement::new(
            vec![
                (ax0 * km, ay0 * km),
                (ax1 * km, ay0 * km),
                (ax1 * km, ay1 * km),
                (ax0 * km, ay1 * km),
                (ax0 * km, ay0 * km),
            ],
            6,
            4,
            BLACK.stroke_width(1),
        ))?;

        // Threats: translucent filled footprints.
        for t in &m.threats {
            let c = (t.center[0] * km, t.center[1] * km);
            let r = rpx(footprint(t.center[2], t.radius));
            pa.draw(&Circle::new(c, r, THREAT.mix(0.16).filled()))?;
            pa.draw(&Circle::new(c, r, THREAT.stroke_width(2)))?;
        }
        // No-fly zones: hatched cylinders.
        for z in &m.no_fly_zones {
            let c = (z.center[0] * km, z.center[1] * km);
            let r = z.radius * km;
            pa.draw(&Circle::new(c, rpx(z.radius), ZONE.mix(0.08).filled()))?;
            let step = 0.35; // km between hatch lines
            let n = (r / step).floor() as i32;
            let s2 = std::f64::consts::FRAC_1_SQRT_2;
            for k in -n..=n {
                let d = k as f64 * step;
                let half = (r * r - d * d).max(0.0).sqrt();
                // Lines along (1, 1), offset along (1, -1).
                let (ox, oy) = (c.0 + d * s2, c.1 - d * s2);
                pa.draw(&PathElement::new(
                    vec![
                        (ox - half * s2, oy - half * s2),
                        (ox + half * s2, oy + half * s2),
                    ],
                    ZONE.mix(0.6).stroke_width(1),
                ))?;
            }
            pa.draw(&Circle::new(c, rpx(z.radius), ZONE.stroke_width(2)))?;
        }
        // Trajectories.
        for s in series {
            for seg in segments(s.pos.iter().map(|p| (p[0] * km, p[1] * km))) {
                let seg = thin(&seg, px_per_km, px_per_km, MIN_PX);
                pa.draw(&PathElement::new(seg, s.color.stroke_width(3)))?;
            }
        }
        // Vehicles: AAR boxes and initial points.
        let [dx, dy, _] = m.release.half_widths;
        for (j, v) in m.vehicles.iter().enumerate() {
            let col = color(j);
            let (ax, ay) = (v.aar_center[0], v.aar_center[1]);
            pa.draw(&Rectangle::new(
                [
                    ((ax - dx) * km, (ay - dy) * km),
                    ((ax + dx) * km, (ay + dy) * km),
                ],
                col.stroke_width(2),
            ))?;
            let ip = (v.ip[0] * km, v.ip[1] * km);
            pa.draw(&Circle::new(ip, 6, col.filled()))?;
            pa.draw(&Circle::new(ip, 6, BLACK.stroke_width(1)))?;
            pa.draw(
                &(EmptyElement::at(ip)
                    + Text::new(
                        format!("{} IP", v.name),
                        (0, 12),
                        font_at(15.0, HPos::Center, VPos::Top),
                    )),
            )?;
        }
        // Radars and targets.
        for (name, r) in &m.radars {
            let p = (r.position[0] * km, r.position[1] * km);
            pa.draw(&TriangleMarker::new(p, 9, BLACK.filled()))?;
            pa.draw(
                &(EmptyElement::at(p)
                    + Text::new(
                        name.clone(),
                        (12, 0),
                        font_at(15.0, HPos::Left, VPos::Center),
                    )),
            )?;
        }
        let mut seen: Vec<&str> = Vec::new();
        for v in &m.vehicles {
            if seen.contains(&v.target_name.as_str()) {
                continue;
            }
            seen.push(&v.target_name);
            let p = (v.target[0] * km, v.target[1] * km);
            pa.draw(&Cross::new(p, 7, TARGET.stroke_width(3)))?;
            pa.draw(
                &(EmptyElement::at(p)
                    + Text::new(
                        v.target_name.clone(),
                        (12, 0),
                        font_at(15.0, HPos::Left, VPos::Center).color(&TARGET),
                    )),
            )?;
        }
        // Obstacle names on a white tag, last so nothing hides them.
        let names = m
            .threats
            .iter()
            .map(|t| (&t.name, t.center[0], t.center[1], THREAT))
            .chain(
                m.no_fly_zones
                    .iter()
                    .map(|z| (&z.name, z.center[0], z.center[1], ZONE)),
            );
        for (name, x, y, col) in names {
            let p = (x * km, y * km);
            let tw = text_width(name, 16.0) / 2 + 4;
            pa.draw(
                &(EmptyElement::at(p)
                    + Rectangle::new([(-tw, -11), (tw, 11)], WHITE.mix(0.85).filled())
                    + Text::new(
                        name.clone(),
                        (0, 0),
                        font_at(16.0, HPos::Center, VPos::Center).color(&col),
                    )),
            )?;
        }

        // Legend panel.
        let mut items: Vec<Item> = series
            .iter()
            .map(|s| {
                item(
                    format!("{} (T = {:.1} s)", s.name, s.duration),
                    Glyph::Line(s.color),
                )
            })
            .collect();
        items.push(item("threat (ground footprint)", Glyph::Threat));
        items.push(item("no-fly zone", Glyph::Zone));
        items.push(item("radar", Glyph::Radar));
        items.push(item("target", Glyph::Target));
        for (j, v) in m.vehicles.iter().enumerate() {
            items.push(item(format!("AAR box {}", v.name), Glyph::Aar(color(j))));
        }
        for (j, v) in m.vehicles.iter().enumerate() {
            items.push(item(
                format!("initial point {}", v.name),
                Glyph::Ip(color(j)),
            ));
        }
        items.push(item("mission area", Glyph::Area));
        let x = 8;
        let mut y = 40;
        right.draw(&Text::new(
            "Legend".to_string(),
            (x, y - 22),
            font_at(18.0, HPos::Left, VPos::Center),
        ))?;
        for it in &items {
            draw_glyph(&right, it.glyph, x, y)?;
            right.draw(&Text::new(
                it.label.clone(),
                (x + GLYPH_W + 8, y),
                font_at(15.0, HPos::Left, VPos::Center),
            ))?;
            y += 28;
        }
        y += 10;
        for line in [
            format!("d_safe = {:.0} m", m.safety_radius),
            format!("h limits {:.0} .. {:.0} m", m.limits.h[0], m.limits.h[1]),
        ] {
            right.draw(&Text::new(
                line,
                (x, y),
                font_at(14.0, HPos::Left, VPos::Center),
            ))?;
            y += 22;
        }
        root.present()?;
    }
    Ok(buf)
}

// ---------------------------------------------------------------- time plots

/// One panel of a stacked time plot.
struct Panel {
    /// Axis label with unit.
    ylabel: String,
    /// Curves: colour and points.
    curves: Vec<(RGBColor, Vec<(f64, f64)>)>,
    /// Limit lines (dashed).
    limits: Vec<f64>,
    /// Smallest y span shown.
    min_span: f64,
    /// Widen the axis to every limit (else only to limits near the data,
    /// noting the others as off scale).
    all_limits: bool,
    /// Unit for the off-scale note.
    unit: &'static str,
}

/// Draw stacked panels sharing the x axis `x_range` into `body`.
fn draw_panels(body: &Area, xlabel: &str, x_range: (f64, f64), panels: &[Panel]) -> Res<()> {
    let areas = body.split_evenly((panels.len(), 1));
    for (area, p) in areas.iter().zip(panels) {
        let data = min_max(p.curves.iter().flat_map(|(_, c)| c.iter().map(|q| q.1)));
        let (dlo, dhi) =
            data.unwrap_or_else(|| min_max(p.limits.iter().copied()).unwrap_or((0.0, 1.0)));
        // Show a limit when it is near the data; note it otherwise.
        let span = (dhi - dlo).max(p.min_span);
        let (mut lo, mut hi) = (dlo, dhi);
        let mut off = Vec::new();
        for &l in &p.limits {
            if p.all_limits || (l >= dlo - 3.0 * span && l <= dhi + 3.0 * span) {
                lo = lo.min(l);
                hi = hi.max(l);
            } else {
                off.push(l);
            }
        }
        let (lo, hi) = padded((lo, hi), p.min_span);
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .margin_right(28)
            .x_label_area_size(44)
            .y_label_area_size(78)
            .build_cartesian_2d(x_range.0..x_range.1, lo..hi)?;
        chart
            .configure_mesh()
            .x_desc(xlabel)
            .y_desc(p.ylabel.as_str())
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .axis_desc_style(font(17.0))
            .label_style(font(14.0))
            .bold_line_style(GRID)
            .light_line_style(WHITE)
            .draw()?;
        for &l in &p.limits {
            if l >= lo && l <= hi {
                chart.draw_series(DashedLineSeries::new(
                    vec![(x_range.0, l), (x_range.1, l)],
                    8,
                    5,
                    LIMIT.stroke_width(2),
                ))?;
            }
        }
        let (sx, sy) = scale(chart.plotting_area().dim_in_pixel(), x_range, (lo, hi));
        for (col, pts) in &p.curves {
            for seg in segments(pts.iter().copied()) {
                let seg = thin(&seg, sx, sy, MIN_PX);
                chart.draw_series(LineSeries::new(seg, col.stroke_width(2)))?;
            }
        }
        if !off.is_empty() {
            let vals: Vec<String> = off.iter().map(|l| format!("{}", round_sig(*l))).collect();
            chart.plotting_area().draw(
                &(EmptyElement::at((x_range.0, hi))
                    + Text::new(
                        format!("limit {} {} off scale", vals.join(", "), p.unit),
                        (8, 6),
                        font_at(14.0, HPos::Left, VPos::Top).color(&LIMIT),
                    )),
            )?;
        }
    }
    Ok(())
}

/// A tick label: at most 6 decimals, no trailing zeros.
fn tick(v: &f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// A value rounded to 4 significant digits for labels.
fn round_sig(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let p = 10f64.powi(3 - v.abs().log10().floor() as i32);
    (v * p).round() / p
}

fn time_range(series: &[Series]) -> (f64, f64) {
    let t = series
        .iter()
        .map(|s| s.duration)
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max);
    (0.0, if t > 0.0 { t } else { 1.0 })
}

fn vehicle_items(series: &[Series], limits: bool) -> Vec<Item> {
    let mut items: Vec<Item> = series
        .iter()
        .map(|s| {
            item(
                format!("{} (T = {:.1} s)", s.name, s.duration),
                Glyph::Line(s.color),
            )
        })
        .collect();
    if limits {
        items.push(item("limits (Table 1)", Glyph::Dashed(LIMIT)));
    }
    items
}

fn curves(series: &[Series], f: impl Fn(&Series) -> &[f64]) -> Vec<(RGBColor, Vec<(f64, f64)>)> {
    series
        .iter()
        .map(|s| {
            let y = f(s);
            (
                s.color,
                s.t.iter().copied().zip(y.iter().copied()).collect(),
            )
        })
        .collect()
}

fn stacked(
    title: &str,
    size: (u32, u32),
    items: &[Item],
    xlabel: &str,
    x_range: (f64, f64),
    panels: &[Panel],
) -> Res<String> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        let body = frame(&root, title, items)?;
        draw_panels(&body, xlabel, x_range, panels)?;
        root.present()?;
    }
    Ok(buf)
}

fn altitude(input: &PlotInput, series: &[Series]) -> Res<String> {
    let m = input.mission;
    let h: Vec<Vec<f64>> = series
        .iter()
        .map(|s| s.pos.iter().map(|p| p[2]).collect())
        .collect();
    let panel = Panel {
        ylabel: "altitude h (m)".into(),
        curves: series
            .iter()
            .zip(&h)
            .map(|(s, h)| {
                (
                    s.color,
                    s.t.iter().copied().zip(h.iter().copied()).collect(),
                )
            })
            .collect(),
        limits: m.limits.h.to_vec(),
        min_span: 200.0,
        all_limits: true,
        unit: "m",
    };
    stacked(
        &format!("{}: altitude", m.name),
        (1000, 560),
        &vehicle_items(series, true),
        "t (s)",
        time_range(series),
        &[panel],
    )
}

fn states(input: &PlotInput, series: &[Series]) -> Res<String> {
    let m = input.mission;
    let l = &m.limits;
    let panels = [
        Panel {
            ylabel: "speed v (m/s)".into(),
            curves: curves(series, |s| &s.v),
            limits: l.v.to_vec(),
            min_span: 10.0,
            all_limits: true,
            unit: "m/s",
        },
        Panel {
            ylabel: "flight-path angle γ (deg)".into(),
            curves: curves(series, |s| &s.gamma),
            limits: l.gamma.iter().map(|g| g * DEG).collect(),
            min_span: 5.0,
            all_limits: false,
            unit: "deg",
        },
        Panel {
            ylabel: "heading ψ (deg)".into(),
            curves: curves(series, |s| &s.psi),
            limits: Vec::new(),
            min_span: 10.0,
            all_limits: true,
            unit: "deg",
        },
    ];
    stacked(
        &format!("{}: states", m.name),
        (1000, 1000),
        &vehicle_items(series, true),
        "t (s)",
        time_range(series),
        &panels,
    )
}

fn controls(input: &PlotInput, series: &[Series]) -> Res<String> {
    let m = input.mission;
    let l = &m.limits;
    let panels = [
        Panel {
            ylabel: "bank angle μ (deg)".into(),
            curves: curves(series, |s| &s.mu),
            limits: l.mu.iter().map(|g| g * DEG).collect(),
            min_span: 5.0,
            all_limits: true,
            unit: "deg",
        },
        Panel {
            ylabel: "longitudinal load n_x (g)".into(),
            curves: curves(series, |s| &s.n_x),
            limits: l.n_x.to_vec(),
            min_span: 0.1,
            all_limits: true,
            unit: "g",
        },
        Panel {
            ylabel: "normal load n_h (g)".into(),
            curves: curves(series, |s| &s.n_h),
            limits: l.n_h.to_vec(),
            min_span: 0.5,
            all_limits: true,
            unit: "g",
        },
    ];
    stacked(
        &format!("{}: controls", m.name),
        (1000, 1000),
        &vehicle_items(series, true),
        "t (s)",
        time_range(series),
        &panels,
    )
}

fn separation(input: &PlotInput, series: &[Series]) -> Res<String> {
    let m = input.mission;
    let g = m.g;
    let trs = input.trajectories;
    let mut items = Vec::new();
    let mut curves = Vec::new();
    let mut t_max: f64 = 0.0;
    let mut p = 0;
    for j in 0..trs.len() {
        for k in j + 1..trs.len() {
            let t_end = trs[j].duration.min(trs[k].duration);
            let col = if trs.len() == 2 {
                RGBColor(31, 119, 180)
            } else {
                color(p)
            };
            p += 1;
            let pts: Vec<(f64, f64)> = (0..SAMPLES)
                .map(|i| {
                    let t = t_end * i as f64 / (SAMPLES - 1) as f64;
                    let a = trs[j].state(t / trs[j].duration, g).pos;
                    let b = trs[k].state(t / trs[k].duration, g).pos;
                    let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2))
                        .sqrt();
                    (t, d * 1e-3)
                })
                .collect();
            let dmin = min_max(pts.iter().map(|q| q.1)).map_or(f64::NAN, |r| r.0);
            items.push(item(
                format!(
                    "{} – {} (min {:.2} km)",
                    series[j].name, series[k].name, dmin
                ),
                Glyph::Line(col),
            ));
            curves.push((col, pts));
            if t_end.is_finite() {
                t_max = t_max.max(t_end);
            }
        }
    }
    items.push(item(
        format!("d_safe = {:.2} km", m.safety_radius * 1e-3),
        Glyph::Dashed(THREAT),
    ));
    let data = min_max(curves.iter().flat_map(|(_, c)| c.iter().map(|q| q.1)));
    let hi = data
        .map_or(1.0, |r| r.1)
        .max(m.safety_radius * 1e-3)
        .max(0.1)
        * 1.05;
    let x_range = (0.0, if t_max > 0.0 { t_max } else { 1.0 });
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (1000, 560)).into_drawing_area();
        let body = frame(&root, &format!("{}: pairwise separation", m.name), &items)?;
        let mut chart = ChartBuilder::on(&body)
            .margin(8)
            .margin_right(28)
            .x_label_area_size(44)
            .y_label_area_size(78)
            .build_cartesian_2d(x_range.0..x_range.1, 0.0..hi)?;
        chart
            .configure_mesh()
            .x_desc("common time t (s)")
            .y_desc("distance (km)")
            .x_label_formatter(&tick)
            .y_label_formatter(&tick)
            .axis_desc_style(font(17.0))
            .label_style(font(14.0))
            .bold_line_style(GRID)
            .light_line_style(WHITE)
            .draw()?;
        let ds = m.safety_radius * 1e-3;
        chart.draw_series(DashedLineSeries::new(
            vec![(x_range.0, ds), (x_range.1, ds)],
            8,
            5,
            THREAT.stroke_width(2),
        ))?;
        let (sx, sy) = scale(chart.plotting_area().dim_in_pixel(), x_range, (0.0, hi));
        for (col, pts) in curves {
            for seg in segments(pts) {
                let seg = thin(&seg, sx, sy, MIN_PX);
                chart.draw_series(LineSeries::new(seg, col.stroke_width(2)))?;
            }
        }
        root.present()?;
    }
    Ok(buf)
}

/// Reads one figure of an iterate.
type Getter = fn(&IterRecord) -> f64;

/// Smallest value shown on the log axes.
const LOG_FLOOR: f64 = 1e-16;

/// A history on the iteration axis of all its stages: a new stage starts
/// at every record with `iter == 0` (its starting point); the iterations of
/// stage s are counted on from the last iteration of stage s - 1, so the
/// axis ends at the solve's total iteration count. Returns the stages'
/// points `(x, record)`, the x of every stage boundary and the total.
pub fn stage_axis(h: &[IterRecord]) -> StageAxis<'_> {
    let mut stages: Vec<Vec<(f64, &IterRecord)>> = Vec::new();
    let mut bounds = Vec::new();
    let mut offset = 0usize;
    let mut last = 0usize;
    for (k, r) in h.iter().enumerate() {
        if k == 0 || r.iter == 0 || r.iter < last {
            if k > 0 {
                offset += last;
                bounds.push(offset as f64);
            }
            stages.push(Vec::new());
        }
        last = r.iter;
        if let Some(st) = stages.last_mut() {
            st.push(((offset + r.iter) as f64, r));
        }
    }
    StageAxis {
        stages,
        boundaries: bounds,
        total: offset + last,
    }
}

/// A history laid out on the iteration axis of its stages ([`stage_axis`]).
#[derive(Clone, Debug)]
pub struct StageAxis<'a> {
    /// Per stage, its records with their x on the axis.
    pub stages: Vec<Vec<(f64, &'a IterRecord)>>,
    /// x of the start of every stage after the first.
    pub boundaries: Vec<f64>,
    /// Iterations of all stages (the solve's count).
    pub total: usize,
}

fn convergence(input: &PlotInput) -> Res<String> {
    let m = input.mission;
    let hist: Vec<(&String, &Vec<IterRecord>)> = input
        .histories
        .iter()
        .filter(|(_, h)| !h.is_empty())
        .map(|(n, h)| (n, h))
        .collect();
    let axes: Vec<_> = hist.iter().map(|(_, h)| stage_axis(h)).collect();
    let mut items: Vec<Item> = hist
        .iter()
        .zip(&axes)
        .enumerate()
        .map(|(i, ((n, _), a))| {
            let total = a.total;
            let st = if a.stages.len() > 1 {
                format!(", {} stages", a.stages.len())
            } else {
                String::new()
            };
            item(
                format!("{n} ({total} iterations{st})"),
                Glyph::Line(color(i)),
            )
        })
        .collect();
    if axes.iter().any(|a| !a.boundaries.is_empty()) {
        items.push(item("stage boundary", Glyph::Dashed(LIMIT)));
    }
    let x_hi = axes.iter().map(|a| a.total).max().unwrap_or(1).max(1) as f64;
    let clamp = |v: f64| if v.is_finite() { v.max(LOG_FLOOR) } else { v };
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (1000, 820)).into_drawing_area();
        let body = frame(&root, &format!("{}: convergence", m.name), &items)?;
        let areas = body.split_evenly((2, 1));
        let kinds: [(&str, Getter); 2] = [
            ("primal infeasibility", |r| r.primal_infeasibility),
            ("dual infeasibility", |r| r.dual_infeasibility),
        ];
        for (area, (label, get)) in areas.iter().zip(kinds) {
            let vals = hist
                .iter()
                .flat_map(|(_, h)| h.iter().map(|r| clamp(get(r))));
            let (lo, hi) = min_max(vals).unwrap_or((1e-8, 1.0));
            let lo = 10f64.powf(lo.log10().floor());
            let mut hi = 10f64.powf(hi.log10().ceil());
            if hi <= lo {
                hi = lo * 10.0;
            }
            let mut chart = ChartBuilder::on(area)
                .margin(8)
                .margin_right(28)
                .x_label_area_size(44)
                .y_label_area_size(78)
                .build_cartesian_2d(0.0..x_hi, (lo..hi).log_scale())?;
            chart
                .configure_mesh()
                .x_desc("iteration")
                .x_labels((x_hi as usize + 1).min(11))
                .x_label_formatter(&tick)
                .y_desc(label)
                .y_label_formatter(&|v| format!("{:.0e}", v))
                .axis_desc_style(font(17.0))
                .label_style(font(14.0))
                .bold_line_style(GRID)
                .light_line_style(WHITE)
                .draw()?;
            for (i, ((_, h), a)) in hist.iter().zip(&axes).enumerate() {
                let col = color(i);
                for &b in &a.boundaries {
                    chart.draw_series(std::iter::once(DashedPathElement::new(
                        vec![(b, lo), (b, hi)],
                        6,
                        4,
                        LIMIT.stroke_width(1),
                    )))?;
                }
                for st in &a.stages {
                    let pts = st.iter().map(|&(x, r)| (x, clamp(get(r))));
                    for seg in segments(pts) {
                        chart.draw_series(LineSeries::new(seg.clone(), col.stroke_width(2)))?;
                        // Iterates as dots while they stay apart.
                        if h.len() <= 120 {
                            chart.draw_series(
                                seg.iter().map(|&q| Circle::new(q, 3, col.filled())),
                            )?;
                        }
                    }
                }
            }
        }
        root.present()?;
    }
    Ok(buf)
}
