//! Time histories: altitude, states, controls (Figs 3 and 6) and the pairwise
//! separation (Fig 5).

use super::terms::{Quantity, RowPanel, TermTraces};
use super::*;

/// One panel of a stacked time plot.
#[derive(Default)]
pub(super) struct Panel {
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
    unit: String,
    /// Bounds of the scenario's own terms on this quantity: value and
    /// label (dashed, labelled at the right end).
    marks: Vec<(f64, String)>,
    /// Terminal conditions at arrival: t, value, bounds, colour.
    arrivals: Vec<(f64, f64, f64, f64, RGBColor)>,
    /// Spans of t where the quantity is undefined (shaded).
    gaps: Vec<(f64, f64)>,
    /// A note in the top-left corner.
    note: Option<String>,
}

/// Colour of the scenario's own term bounds.
const USER: RGBColor = RGBColor(0, 110, 90);

/// The y range of a panel: data, limits near it (the others noted as off
/// scale), marks and arrival bounds.
fn panel_range(p: &Panel) -> ((f64, f64), Vec<f64>) {
    let data = min_max(p.curves.iter().flat_map(|(_, c)| c.iter().map(|q| q.1)));
    let (dlo, dhi) =
        data.unwrap_or_else(|| min_max(p.limits.iter().copied()).unwrap_or((0.0, 1.0)));
    let span = (dhi - dlo).max(p.min_span);
    let (mut lo, mut hi) = (dlo, dhi);
    let mut off = Vec::new();
    let near = |l: f64| l >= dlo - 3.0 * span && l <= dhi + 3.0 * span;
    for &l in &p.limits {
        if p.all_limits || near(l) {
            lo = lo.min(l);
            hi = hi.max(l);
        } else {
            off.push(l);
        }
    }
    let extra = p
        .marks
        .iter()
        .map(|m| m.0)
        .chain(p.arrivals.iter().flat_map(|a| [a.1, a.2, a.3]));
    for l in extra.filter(|l| l.is_finite()) {
        if near(l) {
            lo = lo.min(l);
            hi = hi.max(l);
        }
    }
    (padded((lo, hi), p.min_span), off)
}

/// Draw stacked panels sharing the x axis `x_range` into `body`.
pub(super) fn draw_panels(
    body: &Area,
    xlabel: &str,
    x_range: (f64, f64),
    panels: &[Panel],
) -> Res<()> {
    let areas = body.split_evenly((panels.len(), 1));
    for (area, p) in areas.iter().zip(panels) {
        let ((lo, hi), off) = panel_range(p);
        let mut chart = time_chart(area, x_range, (lo, hi), xlabel, p.ylabel.as_str())?;
        for &(t0, t1) in &p.gaps {
            chart.draw_series(std::iter::once(Rectangle::new(
                [(t0, lo), (t1, hi)],
                SHADE.filled(),
            )))?;
        }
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
        for (l, label) in &p.marks {
            if *l >= lo && *l <= hi {
                chart.draw_series(DashedLineSeries::new(
                    vec![(x_range.0, *l), (x_range.1, *l)],
                    4,
                    4,
                    USER.stroke_width(2),
                ))?;
                chart.plotting_area().draw(
                    &(EmptyElement::at((x_range.1, *l))
                        + Text::new(
                            label.clone(),
                            (-6, -4),
                            font_at(14.0, HPos::Right, VPos::Bottom).color(&USER),
                        )),
                )?;
            }
        }
        let (sx, sy) = scale(chart.plotting_area().dim_in_pixel(), x_range, (lo, hi));
        for (col, pts) in &p.curves {
            for seg in segments(pts.iter().copied()) {
                let seg = thin(&seg, sx, sy, MIN_PX);
                chart.draw_series(LineSeries::new(seg, col.stroke_width(2)))?;
            }
        }
        for &(t, v, blo, bhi, col) in &p.arrivals {
            let (b0, b1) = (blo.max(lo), bhi.min(hi));
            if t.is_finite() && b0 <= b1 {
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(t, b0), (t, b1)],
                    col.stroke_width(3),
                )))?;
                for b in [blo, bhi].into_iter().filter(|b| *b >= lo && *b <= hi) {
                    chart.plotting_area().draw(
                        &(EmptyElement::at((t, b))
                            + PathElement::new(vec![(-7, 0), (7, 0)], col.stroke_width(3))),
                    )?;
                }
            }
            if t.is_finite() && v.is_finite() {
                chart.draw_series(std::iter::once(Circle::new((t, v), 5, col.filled())))?;
                chart.draw_series(std::iter::once(Circle::new(
                    (t, v),
                    5,
                    BLACK.stroke_width(1),
                )))?;
            }
        }
        let mut notes: Vec<String> = p.note.iter().cloned().collect();
        if !off.is_empty() {
            let vals: Vec<String> = off.iter().map(|l| format!("{}", round_sig(*l))).collect();
            notes.push(format!("limit {} {} off scale", vals.join(", "), p.unit));
        }
        for (i, n) in notes.into_iter().enumerate() {
            let y = 6 + 20 * i as i32;
            let tw = text_width(&n, 14.0) + 8;
            chart.plotting_area().draw(
                &(EmptyElement::at((x_range.0, hi))
                    + Rectangle::new([(4, y - 2), (4 + tw, y + 17)], WHITE.mix(0.85).filled())
                    + Text::new(
                        n,
                        (8, y),
                        font_at(14.0, HPos::Left, VPos::Top).color(&LIMIT),
                    )),
            )?;
        }
    }
    Ok(())
}

/// The scenario's bounds and the terminal conditions of quantity `q` on
/// panel `p`.
fn add_terms(p: &mut Panel, q: Quantity, tr: &TermTraces, unit: &str) {
    for b in tr.bounds.iter().filter(|b| b.quantity == q) {
        if b.lo.is_finite() {
            p.marks
                .push((b.lo, format!("{} ≥ {} {unit}", b.label, round_sig(b.lo))));
        }
        if b.hi.is_finite() {
            p.marks
                .push((b.hi, format!("{} ≤ {} {unit}", b.label, round_sig(b.hi))));
        }
    }
    for a in tr.arrivals.iter().filter(|a| a.quantity == q) {
        p.arrivals
            .push((a.t, a.value, a.lo, a.hi, color(a.vehicle)));
    }
}

/// Legend items of the term marks drawn on `panels`.
fn term_items(panels: &[Panel]) -> Vec<Item> {
    let mut items = Vec::new();
    if panels.iter().any(|p| !p.marks.is_empty()) {
        items.push(item("scenario term bounds", Glyph::Dashed(USER)));
    }
    if panels.iter().any(|p| !p.arrivals.is_empty()) {
        items.push(item("at arrival (bar: terminal bounds)", Glyph::Ip(LIMIT)));
    }
    if panels.iter().any(|p| !p.gaps.is_empty()) {
        items.push(item("undefined (zero load)", Glyph::Shade));
    }
    items
}

/// A tick label: at most 6 decimals, no trailing zeros.
pub(super) fn tick(v: &f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// A value rounded to 4 significant digits for labels.
pub(super) fn round_sig(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let p = 10f64.powi(3 - v.abs().log10().floor() as i32);
    (v * p).round() / p
}

pub(super) fn time_range(series: &[Series]) -> (f64, f64) {
    let t = series
        .iter()
        .map(|s| s.duration)
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max);
    (0.0, if t > 0.0 { t } else { 1.0 })
}

pub(super) fn vehicle_items(series: &[Series], limits: bool) -> Vec<Item> {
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

pub(super) fn curves(
    series: &[Series],
    f: impl Fn(&Series) -> &[f64],
) -> Vec<(RGBColor, Vec<(f64, f64)>)> {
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

/// A figure of panels stacked over true time: `MISSION: what`, the legend
/// of the vehicles, the limits and the terms the panels draw.
fn over_time(
    m: &Mission,
    what: &str,
    size: (u32, u32),
    series: &[Series],
    panels: &[Panel],
) -> Res<String> {
    let mut items = vehicle_items(series, true);
    items.extend(term_items(panels));
    let title = format!("{}: {what}", m.name);
    stacked(&title, size, &items, "t (s)", time_range(series), panels)
}

pub(super) fn stacked(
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

pub(super) fn altitude(input: &PlotInput, series: &[Series], tr: &TermTraces) -> Res<String> {
    let m = input.mission;
    let mut panel = Panel {
        ylabel: "altitude h (m)".into(),
        curves: curves(series, |s| &s.h),
        limits: m.limits.h.to_vec(),
        min_span: 200.0,
        all_limits: true,
        unit: "m".into(),
        ..Panel::default()
    };
    add_terms(&mut panel, Quantity::H, tr, "m");
    let panels = [panel];
    over_time(m, "altitude", (1000, 560), series, &panels)
}

pub(super) fn states(input: &PlotInput, series: &[Series], tr: &TermTraces) -> Res<String> {
    let m = input.mission;
    let l = &m.limits;
    let mut panels = [
        Panel {
            ylabel: "speed v (m/s)".into(),
            curves: curves(series, |s| &s.v),
            limits: l.v.to_vec(),
            min_span: 10.0,
            all_limits: true,
            unit: "m/s".into(),
            ..Panel::default()
        },
        Panel {
            ylabel: "flight-path angle γ (deg)".into(),
            curves: curves(series, |s| &s.gamma),
            limits: l.gamma.iter().map(|g| g * DEG).collect(),
            min_span: 5.0,
            all_limits: false,
            unit: "deg".into(),
            ..Panel::default()
        },
        Panel {
            ylabel: "heading ψ (deg)".into(),
            curves: curves(series, |s| &s.psi),
            min_span: 10.0,
            all_limits: true,
            unit: "deg".into(),
            ..Panel::default()
        },
    ];
    add_terms(&mut panels[0], Quantity::V, tr, "m/s");
    add_terms(&mut panels[1], Quantity::Gamma, tr, "deg");
    over_time(m, "states", (1000, 1000), series, &panels)
}

/// Normal load (g) below which the bank angle `atan2(b, a)` is undefined
/// for the figures (MODEL.md: zero-g arcs).
pub const NH_UNDEFINED: f64 = 0.05;

/// The spans of `t` where `n_h < NH_UNDEFINED`.
fn zero_load_spans(s: &Series) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    let mut open: Option<f64> = None;
    for (k, (&t, &nh)) in s.t.iter().zip(&s.n_h).enumerate() {
        let low = nh.is_finite() && nh < NH_UNDEFINED;
        match (low, open) {
            (true, None) => open = Some(if k > 0 { s.t[k - 1] } else { t }),
            (false, Some(t0)) => {
                out.push((t0, t));
                open = None;
            }
            _ => {}
        }
    }
    if let (Some(t0), Some(&t1)) = (open, s.t.last()) {
        out.push((t0, t1));
    }
    out
}

pub(super) fn controls(input: &PlotInput, series: &[Series], tr: &TermTraces) -> Res<String> {
    let m = input.mission;
    let l = &m.limits;
    // mu is left out where it is undefined (n_h near zero), and shaded
    let mu: Vec<(RGBColor, Vec<(f64, f64)>)> = series
        .iter()
        .map(|s| {
            let pts =
                s.t.iter()
                    .zip(s.mu.iter().zip(&s.n_h))
                    .map(|(&t, (&mu, &nh))| (t, if nh < NH_UNDEFINED { f64::NAN } else { mu }))
                    .collect();
            (s.color, pts)
        })
        .collect();
    let gaps: Vec<(f64, f64)> = series.iter().flat_map(zero_load_spans).collect();
    let note = (!gaps.is_empty()).then(|| {
        format!(
            "μ = atan2(b, a) is undefined where n_h < {NH_UNDEFINED} g (shaded): not drawn there"
        )
    });
    let mut panels = [
        Panel {
            ylabel: "bank angle μ (deg)".into(),
            curves: mu,
            limits: l.mu.iter().map(|g| g * DEG).collect(),
            min_span: 5.0,
            all_limits: true,
            unit: "deg".into(),
            gaps,
            note,
            ..Panel::default()
        },
        Panel {
            ylabel: "longitudinal load n_x (g)".into(),
            curves: curves(series, |s| &s.n_x),
            limits: l.n_x.to_vec(),
            min_span: 0.1,
            all_limits: true,
            unit: "g".into(),
            ..Panel::default()
        },
        Panel {
            ylabel: "normal load n_h (g)".into(),
            curves: curves(series, |s| &s.n_h),
            limits: l.n_h.to_vec(),
            min_span: 0.5,
            all_limits: true,
            unit: "g".into(),
            ..Panel::default()
        },
    ];
    add_terms(&mut panels[0], Quantity::Mu, tr, "deg");
    add_terms(&mut panels[1], Quantity::NX, tr, "g");
    add_terms(&mut panels[2], Quantity::NH, tr, "g");
    over_time(m, "controls", (1000, 1000), series, &panels)
}

/// A row panel of the terms figure.
fn row_panel(r: &RowPanel, pair: bool, n_vehicles: usize) -> Panel {
    // pairs take the colours after the vehicles'
    let col = |i: usize| {
        if pair {
            color(n_vehicles + i)
        } else {
            color(i)
        }
    };
    Panel {
        ylabel: if r.unit.is_empty() {
            r.label.clone()
        } else {
            format!("{} ({})", r.label, r.unit)
        },
        curves: r
            .curves
            .iter()
            .map(|(_, i, pts)| (col(*i), pts.clone()))
            .collect(),
        limits: [r.lo, r.hi].into_iter().filter(|v| v.is_finite()).collect(),
        min_span: 1e-6,
        all_limits: true,
        unit: r.unit.clone(),
        note: pair.then(|| "pairwise, over the common time of each pair".to_string()),
        ..Panel::default()
    }
}

/// Terms figure: obstacle clearance, the scenario's own path and pairwise
/// rows over time with their bounds, and the terminal conditions.
pub(super) fn terms_figure(input: &PlotInput, series: &[Series], tr: &TermTraces) -> Res<String> {
    let m = input.mission;
    let mut panels = Vec::new();
    if tr.clearance.iter().any(|(c, _)| !c.is_empty()) {
        let mut closest = Vec::new();
        let curves = series
            .iter()
            .filter_map(|s| {
                let j = m.vehicles.iter().position(|v| v.name == s.name)?;
                let (c, name) = tr.clearance.get(j)?;
                if c.is_empty() {
                    return None;
                }
                let lo = c.iter().copied().fold(f64::INFINITY, f64::min);
                let obstacle = name.split_once('.').map_or(name.as_str(), |x| x.1);
                closest.push(format!("{} {:.2} km ({obstacle})", s.name, lo * 1e-3));
                Some((
                    s.color,
                    s.t.iter().zip(c).map(|(&t, &v)| (t, v * 1e-3)).collect(),
                ))
            })
            .collect();
        panels.push(Panel {
            ylabel: "obstacle clearance (km)".into(),
            curves,
            limits: vec![0.0],
            min_span: 0.5,
            all_limits: true,
            unit: "km".into(),
            note: Some(format!(
                "smallest over threats and no-fly zones; closest: {}",
                closest.join(", ")
            )),
            ..Panel::default()
        });
    }
    let nv = m.vehicles.len();
    panels.extend(tr.path.iter().map(|r| row_panel(r, false, nv)));
    panels.extend(tr.pair.iter().map(|r| row_panel(r, true, nv)));
    let table = terminal_table(m, &tr.terminal);
    let (w, panel_h) = (1000u32, 300u32);
    let mut items = vehicle_items(series, false);
    let mut pairs: Vec<(usize, &str)> = Vec::new();
    for (_, i, name) in tr
        .pair
        .iter()
        .flat_map(|r| r.curves.iter().map(|c| (0, c.1, &c.0)))
    {
        if !pairs.iter().any(|p| p.0 == i) {
            pairs.push((i, name));
        }
    }
    for (i, name) in pairs {
        items.push(item(name, Glyph::Line(color(nv + i))));
    }
    if !panels.is_empty() {
        items.push(item("bounds", Glyph::Dashed(LIMIT)));
    }
    let h = 48 + 70 + panel_h * panels.len() as u32 + 22 * table.len() as u32 + 30;
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w, h)).into_drawing_area();
        let body = frame(&root, &format!("{}: terms", m.name), &items)?;
        let (top, bottom) = body.split_vertically(panel_h * panels.len() as u32);
        if !panels.is_empty() {
            draw_panels(&top, "t (s)", time_range(series), &panels)?;
        }
        for (i, line) in table.iter().enumerate() {
            let bold = i == 0;
            bottom.draw(&Text::new(
                line.clone(),
                (40, 24 + 22 * i as i32),
                font_at(if bold { 16.0 } else { 14.0 }, HPos::Left, VPos::Center),
            ))?;
        }
        root.present()?;
    }
    Ok(buf)
}

/// The terminal conditions not drawn on a quantity panel, one line each.
fn terminal_table(m: &Mission, lines: &[super::terms::TerminalLine]) -> Vec<String> {
    if lines.is_empty() {
        return Vec::new();
    }
    let mut out = vec!["terminal conditions at arrival (tau = 1):".to_string()];
    for l in lines {
        let name = m.vehicles.get(l.vehicle).map_or("?", |v| v.name.as_str());
        // the fine-grid check's tolerance (scaled units)
        let tol = ctp_model::verify::CheckOptions::for_mission(m).tolerance * l.scale;
        let holds = l.value >= l.lo - tol && l.value <= l.hi + tol;
        let margin = (l.value - l.lo).min(l.hi - l.value);
        out.push(format!(
            "{name}  {}  = {} {u}   bounds [{}, {}] {u}   {} (margin {} {u})",
            l.row,
            round_sig(l.value),
            round_sig(l.lo),
            round_sig(l.hi),
            if holds { "holds" } else { "VIOLATED" },
            round_sig(margin),
            u = l.unit
        ));
    }
    out
}

/// Radar exposure: P_d per radar and PRD of all radars over time, one
/// panel per vehicle (MODEL.md, J_prd).
pub(super) fn exposure(input: &PlotInput, series: &[Series], tr: &TermTraces) -> Res<String> {
    let m = input.mission;
    let radar_col = |k: usize| PALETTE[(k + 3) % PALETTE.len()];
    let panels: Vec<Panel> = series
        .iter()
        .zip(&tr.exposure)
        .map(|(s, e)| {
            let mut curves: Vec<(RGBColor, Vec<(f64, f64)>)> = e
                .per_radar
                .iter()
                .enumerate()
                .map(|(k, p)| (radar_col(k), s.t.iter().copied().zip(p.iter().copied()).collect()))
                .collect();
            curves.push((BLACK, s.t.iter().copied().zip(e.total.iter().copied()).collect()));
            Panel {
                ylabel: format!("{} detection P", s.name),
                curves,
                min_span: 0.05,
                all_limits: true,
                unit: String::new(),
                note: Some(format!(
                    "mean PRD over the flight = {:.4} ({SAMPLES} samples; J_prd uses the collocation grid)",
                    e.mean
                )),
                ..Panel::default()
            }
        })
        .collect();
    let mut items: Vec<Item> = m
        .radars
        .iter()
        .enumerate()
        .map(|(k, (n, _))| item(format!("P_d {n}"), Glyph::Line(radar_col(k))))
        .collect();
    items.push(item("all radars: PRD = 1 - Π(1 - P_d)", Glyph::Line(BLACK)));
    let h = 48 + 40 + 280 * panels.len() as u32;
    stacked(
        &format!(
            "{}: radar exposure (weight w_r = {})",
            m.name,
            round_sig(m.weights[1])
        ),
        (1000, h),
        &items,
        "t (s)",
        time_range(series),
        &panels,
    )
}

pub(super) fn separation(input: &PlotInput, series: &[Series]) -> Res<String> {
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
        let mut chart = time_chart(
            &body,
            x_range,
            (0.0, hi),
            "common time t (s)",
            "distance (km)",
        )?;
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
