//! Solver convergence: primal and dual infeasibility per iteration.

use super::*;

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

pub(super) fn convergence(input: &PlotInput) -> Res<String> {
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
