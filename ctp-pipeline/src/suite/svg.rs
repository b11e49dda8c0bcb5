//! The performance profile (Dolan and Moré, "Benchmarking optimization
//! software with performance profiles", Math. Program. 91, 2002) as a
//! standalone SVG figure, drawn with plotters' SVG backend like the
//! solution figures: one step curve per backend over log2 of the ratio
//! tau, solid and dashed in turn, and dotted where counting worse optima as
//! solved changes the curve (the quality rule of [`crate::quality`]); the
//! legend right of the chart.

use super::report::{Curve, Profile};
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

const COLORS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(140, 86, 75),
];
const GREY: RGBColor = RGBColor(85, 85, 85);
const GRID: RGBColor = RGBColor(221, 221, 221);
/// Figure size and the width of the legend column, px.
const SIZE: (u32, u32) = (720, 440);
const LEGEND_W: u32 = 190;
/// Dash and gap of the dashed curves, and of the dotted ones, px.
const DASH: (u32, u32) = (7, 4);
const DOT: (u32, u32) = (2, 3);

type Res<T> = Result<T, Box<dyn std::error::Error>>;

/// The profile as a standalone SVG figure (log2 axis of tau). An error is
/// plotters' (the SVG goes to a string, so none is expected).
pub fn profile_svg(p: &Profile, title: &str) -> std::io::Result<String> {
    let mut buf = String::new();
    draw(p, title, &mut buf).map_err(|e| std::io::Error::other(e.to_string()))?;
    Ok(buf)
}

fn font(size: f64) -> TextStyle<'static> {
    // plotters writes `font-size = size / 1.24`
    TextStyle::from(("sans-serif", size * 1.24).into_font()).color(&BLACK)
}

/// One curve's line style: `dashes` None is solid.
#[derive(Clone, Copy)]
struct Style {
    color: RGBColor,
    width: u32,
    dashes: Option<(u32, u32)>,
}

/// The staircase of a curve in (log2 tau, rho) from tau = 1 to `x_end`.
fn staircase(c: &Curve, x_end: f64) -> Vec<(f64, f64)> {
    let mut pts = vec![(0.0, 0.0)];
    let mut last = 0.0;
    for &(tau, rho) in &c.points {
        let x = tau.log2().clamp(0.0, x_end);
        pts.push((x, last));
        pts.push((x, rho));
        last = rho;
    }
    pts.push((x_end, last));
    pts
}

fn draw(p: &Profile, title: &str, buf: &mut String) -> Res<()> {
    let root = SVGBackend::with_string(buf, SIZE).into_drawing_area();
    root.fill(&WHITE)?;
    let root = root.titled(title, font(15.0))?;
    let (chart_area, legend) = root.split_horizontally(SIZE.0 - LEGEND_W);
    let x_end = (p.max_ratio * 1.25).log2().max(1.0).ceil();
    // a little room above rho = 1 and left of tau = 1 so curves there stay visible
    let mut chart = ChartBuilder::on(&chart_area)
        .margin(6)
        .x_label_area_size(42)
        .y_label_area_size(56)
        .build_cartesian_2d(-0.02 * x_end..x_end, 0.0..1.04)?;
    chart
        .configure_mesh()
        .x_labels(x_end as usize + 1)
        .x_label_formatter(&|v| format!("{}", v.exp2().round()))
        .y_labels(6)
        .y_label_formatter(&|v| format!("{v:.1}"))
        .x_desc("tau (ratio to the best backend, log2 scale)")
        .y_desc("share of cases rho(tau)")
        .axis_desc_style(font(13.0))
        .label_style(font(13.0))
        .bold_line_style(GRID)
        .max_light_lines(0)
        .draw()?;
    let mut entries: Vec<(String, Style)> = Vec::new();
    let mut dotted_any = false;
    for (k, c) in p.curves.iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        // the third line style: the same backend counting worse optima as
        // solved, drawn only where it differs
        if let Some(w) = p.converged_curves.get(k).filter(|w| w.points != c.points) {
            dotted_any = true;
            let dotted = Style {
                color,
                width: 2,
                dashes: Some(DOT),
            };
            draw_line(&mut chart, staircase(w, x_end), dotted)?;
        }
        let style = Style {
            color,
            width: 2,
            dashes: (k % 2 == 1).then_some(DASH),
        };
        draw_line(&mut chart, staircase(c, x_end), style)?;
        entries.push((c.backend.clone(), style));
    }
    if dotted_any {
        let style = Style {
            color: GREY,
            width: 2,
            dashes: Some(DOT),
        };
        entries.push(("with worse optima".into(), style));
    }
    draw_legend(&legend, &entries, p.problems)?;
    root.present()?;
    Ok(())
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn draw_line(chart: &mut Chart, pts: Vec<(f64, f64)>, s: Style) -> Res<()> {
    let stroke = s.color.stroke_width(s.width);
    match s.dashes {
        None => {
            chart.draw_series(LineSeries::new(pts, stroke))?;
        }
        Some((dash, gap)) => {
            chart.draw_series(std::iter::once(DashedPathElement::new(
                pts, dash, gap, stroke,
            )))?;
        }
    }
    Ok(())
}

/// The legend: one row per entry, then the number of cases.
fn draw_legend(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    entries: &[(String, Style)],
    problems: usize,
) -> Res<()> {
    let row = |k: usize| 40 + 24 * k as i32;
    let left = font(13.0).pos(Pos::new(HPos::Left, VPos::Center));
    for (k, (label, s)) in entries.iter().enumerate() {
        let (y, stroke) = (row(k), s.color.stroke_width(s.width));
        let pts = vec![(15, y), (45, y)];
        match s.dashes {
            None => area.draw(&PathElement::new(pts, stroke))?,
            Some((dash, gap)) => area.draw(&DashedPathElement::new(pts, dash, gap, stroke))?,
        }
        area.draw(&Text::new(label.clone(), (52, y), left.clone()))?;
    }
    let cases = font(11.0)
        .color(&GREY)
        .pos(Pos::new(HPos::Left, VPos::Center));
    area.draw(&Text::new(
        format!("{problems} cases"),
        (15, row(entries.len()) + 4),
        cases,
    ))?;
    Ok(())
}
