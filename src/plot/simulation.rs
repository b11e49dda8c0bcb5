//! The figures of a closed-loop simulation ([`ctp::simulate`]): the top
//! view of the flown paths over the successive plans, the flown pairwise
//! separation over time, and the latency of every re-plan.

use super::top_view::footprint;
use super::*;
use crate::simulate::{SimReport, TimedEvent};
use ctp_model::bspline::Spline;
use ctp_pipeline::replan::Event;

/// Write `top_view.svg`, `separation.svg` (two or more aircraft) and
/// `latency.svg` (at least one re-plan) of `report` into `dir`.
pub fn write(
    report: &SimReport,
    mission: &Mission,
    events: &[TimedEvent],
    dir: &Path,
) -> Result<Vec<PathBuf>, CtpError> {
    let mut figures = vec![("top_view.svg", top(report, mission, events))];
    if report.flights.len() >= 2 {
        figures.push(("separation.svg", separation(report, mission)));
    }
    if report.replans().next().is_some() {
        figures.push(("latency.svg", latency(report)));
    }
    write_svgs(dir, figures)
}

/// The planned paths (x, y in km) of every plan, by vehicle index, from
/// the plan's start to its arrival.
fn planned(report: &SimReport, mission: &Mission) -> Vec<(usize, Vec<(f64, f64)>)> {
    let mut out = Vec::new();
    for p in &report.plans {
        for v in &p.vehicles {
            let Some(j) = mission.vehicles.iter().position(|m| m.name == v.name) else {
                continue;
            };
            let Ok(sp) = Spline::with_knots(v.knots.clone(), v.control_points.clone()) else {
                continue;
            };
            let pts = (0..=200)
                .map(|i| {
                    let q = sp.eval(i as f64 / 200.0).p;
                    (q[0] * 1e-3, q[1] * 1e-3)
                })
                .collect();
            out.push((j, pts));
        }
    }
    out
}

/// Pop-up obstacles: (name, centre xy km, footprint radius m, time).
fn popups(events: &[TimedEvent]) -> Vec<(String, (f64, f64), f64, f64)> {
    events
        .iter()
        .filter_map(|e| match &e.event {
            Event::Threat {
                name,
                center,
                radius,
            } => Some((
                name.clone(),
                (center[0] * 1e-3, center[1] * 1e-3),
                footprint(center[2], *radius),
                e.at_s,
            )),
            Event::NoFlyZone {
                name,
                center,
                radius,
            } => Some((
                name.clone(),
                (center[0] * 1e-3, center[1] * 1e-3),
                *radius,
                e.at_s,
            )),
            _ => None,
        })
        .collect()
}

fn top(report: &SimReport, m: &Mission, events: &[TimedEvent]) -> Res<String> {
    let km = 1e-3;
    let plans = planned(report, m);
    let pops = popups(events);
    let mut xs = vec![m.area[0][0] * km, m.area[0][1] * km];
    let mut ys = vec![m.area[1][0] * km, m.area[1][1] * km];
    for f in &report.flights {
        xs.extend(f.position.iter().map(|p| p[0] * km));
        ys.extend(f.position.iter().map(|p| p[1] * km));
    }
    let bx = min_max(xs).unwrap_or((0.0, 1.0));
    let by = min_max(ys).unwrap_or((0.0, 1.0));
    let mut items: Vec<Item> = m
        .vehicles
        .iter()
        .enumerate()
        .map(|(j, v)| item(format!("{} flown", v.name), Glyph::Line(color(j))))
        .collect();
    items.push(item("plans (each re-plan)", Glyph::Dashed(LIMIT)));
    items.push(item("re-plan point", Glyph::Dot));
    items.push(item("threat", Glyph::Threat));
    items.push(item("no-fly zone", Glyph::Zone));
    items.push(item("target", Glyph::Target));
    let (w, h) = (1100u32, 1150u32);
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w, h)).into_drawing_area();
        let nre = report.replans().count();
        let failed = report.solves.iter().filter(|s| !s.verified).count();
        let title = format!(
            "{}: closed loop, {} re-plan(s) ({} failed), {}",
            m.name, nre, failed, report.disturbance
        );
        let body = frame(&root, &title, &items)?;
        let (pw, ph) = body.dim_in_pixel();
        let span = ((bx.1 - bx.0) / pw as f64).max((by.1 - by.0) / ph as f64) * 1.08;
        let (cx, cy) = (0.5 * (bx.0 + bx.1), 0.5 * (by.0 + by.1));
        let (hx, hy) = (0.5 * span * pw as f64, 0.5 * span * ph as f64);
        let mut chart = ChartBuilder::on(&body)
            .margin(10)
            .x_label_area_size(46)
            .y_label_area_size(60)
            .build_cartesian_2d(cx - hx..cx + hx, cy - hy..cy + hy)?;
        mesh(&mut chart, "x (km, east)", "y (km, north)", 17.0)?;
        let pa = chart.plotting_area();
        let (dw, _) = pa.dim_in_pixel();
        let px_per_km = dw as f64 / (2.0 * hx);
        let rpx = |r: f64| (r * km * px_per_km).round().max(1.0) as i32;
        for t in &m.threats {
            let c = (t.center[0] * km, t.center[1] * km);
            let r = rpx(footprint(t.center[2], t.radius));
            pa.draw(&Circle::new(c, r, THREAT.mix(0.14).filled()))?;
            pa.draw(&Circle::new(c, r, THREAT.stroke_width(2)))?;
        }
        for z in &m.no_fly_zones {
            let c = (z.center[0] * km, z.center[1] * km);
            pa.draw(&Circle::new(c, rpx(z.radius), ZONE.mix(0.12).filled()))?;
            pa.draw(&Circle::new(c, rpx(z.radius), ZONE.stroke_width(2)))?;
        }
        for (name, c, r, at) in &pops {
            pa.draw(&Circle::new(*c, rpx(*r), THREAT.mix(0.08).filled()))?;
            pa.draw(&Circle::new(*c, rpx(*r), THREAT.stroke_width(1)))?;
            let label = format!("{name} (pop-up, t = {at:.0} s)");
            pa.draw(&Text::new(
                label,
                *c,
                font_at(14.0, HPos::Center, VPos::Center),
            ))?;
        }
        for v in &m.vehicles {
            let p = (v.target[0] * km, v.target[1] * km);
            pa.draw(&Cross::new(p, 7, TARGET.stroke_width(3)))?;
        }
        for (j, pts) in &plans {
            pa.draw(&DashedPathElement::new(
                pts.clone(),
                6,
                4,
                color(*j).mix(0.55).stroke_width(1),
            ))?;
        }
        draw_flights(pa, report, m, px_per_km)?;
    }
    Ok(buf)
}

type Xy<'a> = DrawingArea<
    SVGBackend<'a>,
    plotters::coord::cartesian::Cartesian2d<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
>;

fn draw_flights(pa: &Xy<'_>, report: &SimReport, m: &Mission, px_per_km: f64) -> Res<()> {
    let km = 1e-3;
    for (j, f) in report.flights.iter().enumerate() {
        let j = m
            .vehicles
            .iter()
            .position(|v| v.name == f.name)
            .unwrap_or(j);
        let pts: Vec<(f64, f64)> = f.position.iter().map(|p| (p[0] * km, p[1] * km)).collect();
        let pts = thin(&pts, px_per_km, px_per_km, MIN_PX);
        pa.draw(&PathElement::new(pts, color(j).stroke_width(3)))?;
        for s in report.solves.iter().skip(1) {
            let Some(i) = f.t.iter().position(|&t| t >= s.t_s) else {
                continue;
            };
            let p = f.position[i];
            let c = (p[0] * km, p[1] * km);
            if s.verified {
                pa.draw(&Circle::new(c, 3, BLACK.filled()))?;
            } else {
                pa.draw(&Cross::new(c, 6, THREAT.stroke_width(3)))?;
            }
        }
    }
    Ok(())
}

/// The flown distance of every pair at their common sample times.
fn pair_series(report: &SimReport) -> Vec<(String, Vec<(f64, f64)>)> {
    let fl = &report.flights;
    let mut out = Vec::new();
    for j in 0..fl.len() {
        for k in j + 1..fl.len() {
            let (a, b) = (&fl[j], &fl[k]);
            let mut pts = Vec::new();
            let mut q = 0;
            for (i, &t) in a.t.iter().enumerate() {
                while q < b.t.len() && b.t[q] < t {
                    q += 1;
                }
                if q < b.t.len() && b.t[q] == t {
                    let (p, r) = (a.position[i], b.position[q]);
                    let d = (0..3).map(|c| (p[c] - r[c]).powi(2)).sum::<f64>().sqrt();
                    pts.push((t, d * 1e-3));
                }
            }
            out.push((format!("{} – {}", a.name, b.name), pts));
        }
    }
    out
}

fn separation(report: &SimReport, m: &Mission) -> Res<String> {
    let curves = pair_series(report);
    let ds = m.safety_radius * 1e-3;
    let mut items: Vec<Item> = curves
        .iter()
        .enumerate()
        .map(|(p, (name, pts))| {
            let lo = min_max(pts.iter().map(|q| q.1)).map_or(f64::NAN, |r| r.0);
            item(format!("{name} (min {lo:.2} km)"), Glyph::Line(color(p)))
        })
        .collect();
    items.push(item(format!("d_safe = {ds:.2} km"), Glyph::Dashed(THREAT)));
    let t_max = curves
        .iter()
        .flat_map(|(_, c)| c.iter().map(|q| q.0))
        .fold(1.0, f64::max);
    let hi = curves
        .iter()
        .flat_map(|(_, c)| c.iter().map(|q| q.1))
        .fold(ds, f64::max)
        * 1.05;
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (1000, 560)).into_drawing_area();
        let title = format!("{}: flown separation ({})", m.name, report.disturbance);
        let body = frame(&root, &title, &items)?;
        let mut chart = time_chart(
            &body,
            (0.0, t_max),
            (0.0, hi),
            "time t (s)",
            "distance (km)",
        )?;
        chart.draw_series(DashedLineSeries::new(
            vec![(0.0, ds), (t_max, ds)],
            8,
            5,
            THREAT.stroke_width(2),
        ))?;
        for (p, (_, pts)) in curves.iter().enumerate() {
            chart.draw_series(LineSeries::new(pts.clone(), color(p).stroke_width(2)))?;
        }
    }
    Ok(buf)
}

fn latency(report: &SimReport) -> Res<String> {
    let pts: Vec<(f64, f64, bool)> = report
        .replans()
        .map(|s| (s.t_s, 1e3 * s.latency_s, s.verified))
        .collect();
    let lat: Vec<f64> = pts.iter().map(|p| p.1).collect();
    let med = ctp_pipeline::quality::median(&lat);
    let hi = lat.iter().copied().fold(1.0, f64::max) * 1.15;
    let t_max = pts.iter().map(|p| p.0).fold(1.0, f64::max) * 1.05;
    let items = vec![
        item("verified re-plan", Glyph::Ip(color(2))),
        item("failed (previous plan kept)", Glyph::Threat),
        item(format!("median {med:.1} ms"), Glyph::Dashed(LIMIT)),
    ];
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (1000, 520)).into_drawing_area();
        let title = format!("{}: re-plan latency (wall time)", report.scenario);
        let body = frame(&root, &title, &items)?;
        let mut chart = time_chart(
            &body,
            (0.0, t_max),
            (0.0, hi),
            "re-plan time t (s)",
            "latency (ms)",
        )?;
        chart.draw_series(DashedLineSeries::new(
            vec![(0.0, med), (t_max, med)],
            8,
            5,
            LIMIT.stroke_width(1),
        ))?;
        for &(t, l, ok) in &pts {
            let col = if ok { color(2) } else { THREAT };
            chart.draw_series(LineSeries::new(vec![(t, 0.0), (t, l)], col.stroke_width(2)))?;
            chart.draw_series(std::iter::once(Circle::new((t, l), 5, col.filled())))?;
        }
    }
    Ok(buf)
}
