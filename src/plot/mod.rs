//! SVG figures of a mission and its trajectories, after the paper's
//! Figs 2-6: top view, 3-D view, altitude, states, controls, pairwise
//! separation, the terms' margins, radar exposure and solver convergence;
//! and the same scene as one interactive HTML page ([`html`]).
//!
//! Every figure is rendered into a string with the plotters SVG backend
//! (text is emitted as `<text>` elements, so no font files are needed) and
//! then written to the output directory. Rendering is deterministic: the
//! same input gives byte-identical files.

use crate::CtpError;
use ctp_model::declare::{TermSet, VehicleAt};
use ctp_model::{Mission, Trajectory};
use ctp_solvers::IterRecord;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};

mod convergence;
pub mod html;
pub mod simulation;
pub mod terms;
mod time;
mod top_view;
mod view3d;

use convergence::convergence;
pub use convergence::{stage_axis, StageAxis};
use time::{altitude, controls, exposure, separation, states, terms_figure, time_range};
use time::{round_sig, tick, vehicle_items};
use top_view::top_view;
use view3d::view_3d;

/// What to plot.
pub struct PlotInput<'a> {
    /// The mission (obstacles, radars, targets, limits).
    pub mission: &'a Mission,
    /// One trajectory per vehicle (matched to vehicles by name for colours).
    pub trajectories: &'a [Trajectory],
    /// Iteration histories, one per backend: (backend name, records).
    pub histories: &'a [(String, Vec<IterRecord>)],
    /// Every term of the solve (built-in and the scenario's); `None`: the
    /// mission's built-in terms. Their bounds and margins are drawn.
    pub terms: Option<&'a TermSet>,
}

/// Sample points per trajectory (and per pair for the separation).
pub const SAMPLES: usize = 501;

/// Write every figure that applies to `input` into `dir` (created if
/// missing) and return the paths written, in this order: `top_view.svg`,
/// `view_3d.svg`, `altitude.svg`, `states.svg`, `controls.svg`,
/// `separation.svg` (only with two or more trajectories), `terms.svg`
/// (obstacle clearance, the scenario's own path and pairwise terms and
/// the terminal conditions), `exposure.svg` (only with radars),
/// `convergence.svg` (only with a non-empty history).
pub fn write_plots(input: &PlotInput, dir: &Path) -> Result<Vec<PathBuf>, CtpError> {
    std::fs::create_dir_all(dir).map_err(|source| CtpError::Io {
        path: dir.display().to_string(),
        source,
    })?;
    let series = sample_all(input);
    let tr = terms::trace(input.mission, input.terms, input.trajectories, &series);
    let mut figures: Vec<(&str, Result<String, PlotErr>)> = vec![
        ("top_view.svg", top_view(input, &series)),
        ("view_3d.svg", view_3d(input, &series)),
        ("altitude.svg", altitude(input, &series, &tr)),
        ("states.svg", states(input, &series, &tr)),
        ("controls.svg", controls(input, &series, &tr)),
    ];
    if input.trajectories.len() >= 2 {
        figures.push(("separation.svg", separation(input, &series)));
    }
    figures.push(("terms.svg", terms_figure(input, &series, &tr)));
    if !tr.exposure.is_empty() {
        figures.push(("exposure.svg", exposure(input, &series, &tr)));
    }
    if input.histories.iter().any(|(_, h)| !h.is_empty()) {
        figures.push(("convergence.svg", convergence(input)));
    }
    write_svgs(dir, figures)
}

/// Write each drawn figure into `dir` under its name; the first figure
/// that failed to draw or to write is the error.
fn write_svgs(dir: &Path, figures: Vec<(&str, Res<String>)>) -> Result<Vec<PathBuf>, CtpError> {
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
/// A chart with f64 axes drawn on an [`Area`].
type Chart<'b, 'a> = ChartContext<'b, SVGBackend<'a>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The grid, ticks and axis names of a chart in the figures' one style
/// (`desc_size`: the font size of the axis names).
fn mesh(chart: &mut Chart, x_desc: &str, y_desc: &str, desc_size: f64) -> Res<()> {
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .axis_desc_style(font(desc_size))
        .label_style(font(14.0))
        .bold_line_style(GRID)
        .light_line_style(WHITE)
        .draw()?;
    Ok(())
}

/// The axes of a quantity over time: `x` (time) by `y`, in the layout of
/// every time-history panel.
fn time_chart<'b, 'a>(
    body: &'b Area<'a>,
    x: (f64, f64),
    y: (f64, f64),
    x_desc: &str,
    y_desc: &str,
) -> Res<Chart<'b, 'a>> {
    let mut chart = ChartBuilder::on(body)
        .margin(8)
        .margin_right(28)
        .x_label_area_size(44)
        .y_label_area_size(78)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
    mesh(&mut chart, x_desc, y_desc, 17.0)?;
    Ok(chart)
}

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
/// Shading of spans where a quantity is undefined.
const SHADE: RGBColor = RGBColor(236, 236, 236);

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
    h: Vec<f64>,
    v: Vec<f64>,
    gamma: Vec<f64>,
    psi: Vec<f64>,
    mu: Vec<f64>,
    n_x: Vec<f64>,
    n_h: Vec<f64>,
    /// The full state at each sample (what terms read).
    at: Vec<VehicleAt<f64>>,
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
                h: Vec::with_capacity(SAMPLES),
                v: Vec::with_capacity(SAMPLES),
                gamma: Vec::with_capacity(SAMPLES),
                psi: Vec::with_capacity(SAMPLES),
                mu: Vec::with_capacity(SAMPLES),
                n_x: Vec::with_capacity(SAMPLES),
                n_h: Vec::with_capacity(SAMPLES),
                at: Vec::with_capacity(SAMPLES),
            };
            for k in 0..SAMPLES {
                let tau = k as f64 / (SAMPLES - 1) as f64;
                let st = tr.state(tau, g);
                s.t.push(tau * tr.duration);
                s.pos.push(st.pos);
                s.h.push(st.pos[2]);
                s.v.push(st.v);
                s.gamma.push(st.gamma * DEG);
                s.psi.push(st.psi * DEG);
                s.mu.push(st.mu() * DEG);
                s.n_x.push(st.n_x);
                s.n_h.push(st.n_h());
                s.at.push(tr.at(tau, g));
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
    Dot,
    Shade,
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
        Glyph::Dot => {
            area.draw(&Circle::new(c, 3, BLACK.filled()))?;
        }
        Glyph::Shade => {
            area.draw(&Rectangle::new(
                [(c.0 - 9, c.1 - 8), (c.0 + 9, c.1 + 8)],
                SHADE.filled(),
            ))?;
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
