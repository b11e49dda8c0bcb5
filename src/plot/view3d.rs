//! The 3-D view of the paper's Figs 2 and 4: threat hemispheres (eq 4),
//! no-fly cylinders (eq 5), radars, targets, AAR boxes and every
//! trajectory with its release point and time marks, in plotters' 3-D
//! chart (x east, y north, h up; the altitude axis is stretched, as in the
//! paper, and says so).

use super::*;

/// Azimuth (rad) and elevation of the viewpoint.
const YAW: f64 = 0.62;
const PITCH: f64 = 0.42;
/// Smallest height of the altitude axis, as a fraction of the ground's.
const VERTICAL: f64 = 0.4;
/// Every how many samples a 3-D polyline keeps a point (plotters rounds
/// SVG coordinates to whole pixels; denser points draw a staircase).
const STRIDE: usize = 4;

/// A "nice" step (1, 2 or 5 times a power of ten) near `span / n`.
pub(super) fn nice_step(span: f64, n: f64) -> f64 {
    if span.is_nan() || span <= 0.0 || !span.is_finite() {
        return 1.0;
    }
    let raw = span / n;
    let p = 10f64.powf(raw.log10().floor());
    let m = raw / p;
    let k = if m < 1.5 {
        1.0
    } else if m < 3.5 {
        2.0
    } else if m < 7.5 {
        5.0
    } else {
        10.0
    };
    k * p
}

/// Horizontal bounds (km) of the scene: area, obstacles, trajectories.
fn ground_box(m: &Mission, series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let mut xs = vec![m.area[0][0], m.area[0][1]];
    let mut ys = vec![m.area[1][0], m.area[1][1]];
    for v in &m.vehicles {
        xs.extend([v.ip[0], v.target[0], v.aar_center[0]]);
        ys.extend([v.ip[1], v.target[1], v.aar_center[1]]);
    }
    for s in series {
        xs.extend(s.pos.iter().map(|p| p[0]));
        ys.extend(s.pos.iter().map(|p| p[1]));
    }
    let bx = min_max(xs.iter().map(|x| x * 1e-3)).unwrap_or((0.0, 1.0));
    let by = min_max(ys.iter().map(|y| y * 1e-3)).unwrap_or((0.0, 1.0));
    // equal horizontal scale
    let half = 0.5 * (bx.1 - bx.0).max(by.1 - by.0).max(1.0) * 1.04;
    let (cx, cy) = (0.5 * (bx.0 + bx.1), 0.5 * (by.0 + by.1));
    ((cx - half, cx + half), (cy - half, cy + half))
}

/// Highest point (km) shown: trajectories, threats, AAR boxes, limits.
fn ceiling_km(m: &Mission, series: &[Series]) -> f64 {
    let mut hs: Vec<f64> = series
        .iter()
        .flat_map(|s| s.pos.iter().map(|p| p[2]))
        .collect();
    hs.extend(m.threats.iter().map(|t| t.center[2] + t.radius));
    hs.extend(
        m.vehicles
            .iter()
            .map(|v| v.aar_center[2] + m.release.half_widths[2]),
    );
    let top = min_max(hs).map_or(1.0, |r| r.1) * 1e-3;
    (top * 1.08).max(0.5)
}

pub(super) fn view_3d(input: &PlotInput, series: &[Series]) -> Res<String> {
    let m = input.mission;
    let (w, h) = (1200u32, 1000u32);
    let ((x0, x1), (y0, y1)) = ground_box(m, series);
    let top = ceiling_km(m, series);
    let step = nice_step(time_range(series).1, 6.0);
    let items = legend(series, step);
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w, h)).into_drawing_area();
        let body = frame(&root, &format!("{}: 3-D view", m.name), &items)?;
        let (body, foot) = body.split_vertically(body.dim_in_pixel().1 - 30);
        // the altitude axis gets at least VERTICAL of the ground's length
        let frac = (top / (x1 - x0)).clamp(VERTICAL, 1.0);
        let stretch = frac * (x1 - x0) / top;
        foot.draw(&Text::new(
            if stretch > 1.05 {
                format!(
                    "x east, y north, h up (km); altitude stretched x{:.1} ({} km shown over {} km of ground)",
                    stretch,
                    tick(&round_sig(top)),
                    tick(&round_sig(x1 - x0))
                )
            } else {
                "x east, y north, h up (km), one scale".to_string()
            },
            (w as i32 / 2, 12),
            font_at(14.0, HPos::Center, VPos::Center).color(&LIMIT),
        ))?;
        let mut chart =
            ChartBuilder::on(&body)
                .margin(20)
                .build_cartesian_3d(x0..x1, 0.0..top, y0..y1)?;
        let (pw, ph) = chart.plotting_area().dim_in_pixel();
        let d = (pw.min(ph) * 4 / 5) as i32;
        chart.set_3d_pixel_range((d, (d as f64 * frac).round() as i32, d));
        chart.with_projection(|mut p| {
            p.yaw = YAW;
            p.pitch = PITCH;
            p.scale = 1.0;
            p.into_matrix()
        });
        chart
            .configure_axes()
            .label_style(font(13.0))
            .x_formatter(&tick)
            .y_formatter(&tick)
            .z_formatter(&tick)
            .bold_grid_style(GRID)
            .light_grid_style(WHITE.mix(0.0))
            .max_light_lines(1)
            .draw()?;
        // axis names at the far ends of the axes
        for (txt, p) in [
            ("x east (km)", (x1, 0.0, y0)),
            ("y north (km)", (x0, 0.0, y1)),
            ("h (km)", (x0, top, y0)),
        ] {
            chart.draw_series(std::iter::once(Text::new(
                txt.to_string(),
                p,
                font_at(15.0, HPos::Left, VPos::Bottom),
            )))?;
        }
        draw_zones(&mut chart, m, top)?;
        draw_threats(&mut chart, m)?;
        draw_boxes(&mut chart, m)?;
        for s in series {
            draw_trajectory(&mut chart, s, step)?;
        }
        draw_marks(&mut chart, m)?;
        root.present()?;
    }
    Ok(buf)
}

/// The legend of the 3-D view; time marks every `step` seconds.
fn legend(series: &[Series], step: f64) -> Vec<Item> {
    let mut items = vehicle_items(series, false);
    items.push(item("threat (hemisphere)", Glyph::Threat));
    items.push(item("no-fly zone (cylinder)", Glyph::Zone));
    items.push(item("radar", Glyph::Radar));
    items.push(item("target", Glyph::Target));
    items.push(item("AAR box", Glyph::Aar(LIMIT)));
    items.push(item("release point", Glyph::Ip(BLACK)));
    items.push(item(
        format!(
            "time marks every {} s (labelled every {} s)",
            tick(&step),
            tick(&(2.0 * step))
        ),
        Glyph::Dot,
    ));
    items
}

/// Radars and targets, each with its name.
fn draw_marks(chart: &mut Chart3, m: &Mission) -> Res<()> {
    let km = 1e-3;
    for (name, r) in &m.radars {
        let p = (r.position[0] * km, r.position[2] * km, r.position[1] * km);
        chart.draw_series(std::iter::once(TriangleMarker::new(p, 8, BLACK.filled())))?;
        chart.draw_series(std::iter::once(Text::new(
            name.clone(),
            p,
            font_at(14.0, HPos::Left, VPos::Top),
        )))?;
    }
    let mut seen: Vec<&str> = Vec::new();
    for v in &m.vehicles {
        if seen.contains(&v.target_name.as_str()) {
            continue;
        }
        seen.push(&v.target_name);
        let p = (v.target[0] * km, v.target[2] * km, v.target[1] * km);
        chart.draw_series(std::iter::once(Cross::new(p, 7, TARGET.stroke_width(3))))?;
        chart.draw_series(std::iter::once(Text::new(
            v.target_name.clone(),
            p,
            font_at(14.0, HPos::Left, VPos::Top).color(&TARGET),
        )))?;
    }
    Ok(())
}

type Chart3<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    plotters::coord::ranged3d::Cartesian3d<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
>;

/// Scene point (km) of a mission point (m): (east, up, north).
fn p3(x: f64, y: f64, h: f64) -> (f64, f64, f64) {
    (x * 1e-3, h * 1e-3, y * 1e-3)
}

fn draw_zones(chart: &mut Chart3, m: &Mission, top: f64) -> Res<()> {
    let n = 48;
    for z in &m.no_fly_zones {
        let ring = |h: f64| -> Vec<(f64, f64, f64)> {
            (0..=n)
                .map(|i| {
                    let a = std::f64::consts::TAU * i as f64 / n as f64;
                    p3(
                        z.center[0] + z.radius * a.cos(),
                        z.center[1] + z.radius * a.sin(),
                        h,
                    )
                })
                .collect()
        };
        let h_top = top * 1e3;
        chart.draw_series(std::iter::once(Polygon::new(ring(0.0), ZONE.mix(0.10))))?;
        for hh in [0.0, 0.5 * h_top, h_top] {
            chart.draw_series(std::iter::once(PathElement::new(
                ring(hh),
                ZONE.mix(0.7).stroke_width(1),
            )))?;
        }
        for i in (0..n).step_by(4) {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            let (x, y) = (
                z.center[0] + z.radius * a.cos(),
                z.center[1] + z.radius * a.sin(),
            );
            chart.draw_series(std::iter::once(PathElement::new(
                vec![p3(x, y, 0.0), p3(x, y, h_top)],
                ZONE.mix(0.45).stroke_width(1),
            )))?;
        }
        let c = p3(z.center[0], z.center[1], h_top);
        chart.draw_series(std::iter::once(Text::new(
            z.name.clone(),
            c,
            font_at(14.0, HPos::Center, VPos::Bottom).color(&ZONE),
        )))?;
    }
    Ok(())
}

fn draw_threats(chart: &mut Chart3, m: &Mission) -> Res<()> {
    let n = 48;
    for t in &m.threats {
        let [cx, cy, ch] = t.center;
        // parallels (above the ground) and meridians of the hemisphere
        let lat_ring = |phi: f64| -> Vec<(f64, f64, f64)> {
            (0..=n)
                .map(|i| {
                    let a = std::f64::consts::TAU * i as f64 / n as f64;
                    let r = t.radius * phi.cos();
                    p3(
                        cx + r * a.cos(),
                        cy + r * a.sin(),
                        ch + t.radius * phi.sin(),
                    )
                })
                .collect()
        };
        let r0 = super::top_view::footprint(ch, t.radius);
        let foot: Vec<_> = (0..=n)
            .map(|i| {
                let a = std::f64::consts::TAU * i as f64 / n as f64;
                p3(cx + r0 * a.cos(), cy + r0 * a.sin(), 0.0)
            })
            .collect();
        chart.draw_series(std::iter::once(Polygon::new(foot, THREAT.mix(0.12))))?;
        for k in 0..5 {
            let phi = std::f64::consts::FRAC_PI_2 * k as f64 / 5.0;
            let ring: Vec<_> = lat_ring(phi).into_iter().filter(|p| p.1 >= 0.0).collect();
            if ring.len() > 1 {
                chart.draw_series(std::iter::once(PathElement::new(
                    ring,
                    THREAT.mix(if k == 0 { 0.9 } else { 0.5 }).stroke_width(1),
                )))?;
            }
        }
        for i in (0..n).step_by(6) {
            let a = std::f64::consts::TAU * i as f64 / n as f64;
            let arc: Vec<_> = (0..=24)
                .map(|k| {
                    let phi = std::f64::consts::FRAC_PI_2 * k as f64 / 24.0;
                    let r = t.radius * phi.cos();
                    p3(
                        cx + r * a.cos(),
                        cy + r * a.sin(),
                        ch + t.radius * phi.sin(),
                    )
                })
                .filter(|p| p.1 >= 0.0)
                .collect();
            chart.draw_series(std::iter::once(PathElement::new(
                arc,
                THREAT.mix(0.5).stroke_width(1),
            )))?;
        }
        chart.draw_series(std::iter::once(Text::new(
            t.name.clone(),
            p3(cx, cy, ch + t.radius),
            font_at(14.0, HPos::Center, VPos::Bottom).color(&THREAT),
        )))?;
    }
    Ok(())
}

fn draw_boxes(chart: &mut Chart3, m: &Mission) -> Res<()> {
    let [dx, dy, dh] = m.release.half_widths;
    for (j, v) in m.vehicles.iter().enumerate() {
        let [ax, ay, ah] = v.aar_center;
        let c = |sx: f64, sy: f64, sh: f64| p3(ax + sx * dx, ay + sy * dy, ah + sh * dh);
        let col = color(j);
        for sh in [-1.0, 1.0] {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![
                    c(-1.0, -1.0, sh),
                    c(1.0, -1.0, sh),
                    c(1.0, 1.0, sh),
                    c(-1.0, 1.0, sh),
                    c(-1.0, -1.0, sh),
                ],
                col.stroke_width(2),
            )))?;
        }
        for (sx, sy) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![c(sx, sy, -1.0), c(sx, sy, 1.0)],
                col.stroke_width(2),
            )))?;
        }
    }
    Ok(())
}

fn draw_trajectory(chart: &mut Chart3, s: &Series, step: f64) -> Res<()> {
    let n = s.pos.len();
    let pts: Vec<(f64, f64, f64)> = s
        .pos
        .iter()
        .enumerate()
        .filter(|(k, _)| k % STRIDE == 0 || k + 1 == n)
        .map(|(_, p)| p)
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .map(|p| p3(p[0], p[1], p[2]))
        .collect();
    if pts.is_empty() {
        return Ok(());
    }
    // ground track, then the flight path
    let shadow: Vec<_> = pts.iter().map(|p| (p.0, 0.0, p.2)).collect();
    chart.draw_series(std::iter::once(PathElement::new(
        shadow,
        s.color.mix(0.35).stroke_width(2),
    )))?;
    chart.draw_series(std::iter::once(PathElement::new(
        pts.clone(),
        s.color.stroke_width(3),
    )))?;
    let first = pts[0];
    chart.draw_series(std::iter::once(Circle::new(first, 5, s.color.filled())))?;
    let last = *pts.last().expect("non-empty");
    chart.draw_series(std::iter::once(Circle::new(last, 6, BLACK.filled())))?;
    chart.draw_series(std::iter::once(Circle::new(last, 4, s.color.filled())))?;
    if s.duration.is_finite() && s.duration > 0.0 {
        let mut t = step;
        let mut mark = 0;
        while t < s.duration - 0.25 * step {
            mark += 1;
            let k = ((t / s.duration) * (s.t.len() - 1) as f64).round() as usize;
            if let Some(p) = s.pos.get(k).filter(|p| p.iter().all(|c| c.is_finite())) {
                let q = p3(p[0], p[1], p[2]);
                chart.draw_series(std::iter::once(Circle::new(q, 3, BLACK.filled())))?;
                // every other mark labelled
                if mark % 2 == 0 {
                    chart.draw_series(std::iter::once(Text::new(
                        format!("{} s", tick(&t)),
                        q,
                        font_at(12.0, HPos::Left, VPos::Bottom).color(&LIMIT),
                    )))?;
                }
            }
            t += step;
        }
    }
    Ok(())
}
