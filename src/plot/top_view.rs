//! The top view (x east, y north) after the paper's Figs 2 and 4 seen from above.

use super::*;

/// Ground footprint radius of a hemisphere (0 when it does not reach h = 0).
pub(super) fn footprint(center_h: f64, radius: f64) -> f64 {
    (radius * radius - center_h * center_h).max(0.0).sqrt()
}

pub(super) fn top_view(input: &PlotInput, series: &[Series]) -> Res<String> {
    let m = input.mission;
    let km = 1e-3;
    let (w, h) = (1120u32, 1000u32);
    let legend_w = 300u32;
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, (w, h)).into_drawing_area();
        let body = frame(&root, &format!("{}: top view", m.name), &[])?;
        let (left, right) = body.split_horizontally(w - legend_w);

        let (xs, ys) = extent(m, series);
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
        mesh(&mut chart, "x (km, east)", "y (km, north)", 18.0)?;
        let pa = chart.plotting_area();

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
        obstacles(pa, m, px_per_km)?;
        paths_and_vehicles(pa, m, series, px_per_km)?;
        marks(pa, m)?;
        legend(&right, m, series)?;
        root.present()?;
    }
    Ok(buf)
}

/// Every x and every y the view must hold (m): the area, the obstacles' ground
/// footprints, the radars, the vehicles' points and every trajectory.
fn extent(m: &Mission, series: &[Series]) -> (Vec<f64>, Vec<f64>) {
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
    (xs, ys)
}

/// Threats (translucent filled footprints) and no-fly zones (hatched
/// cylinders), `px_per_km` pixels to the km.
fn obstacles(
    pa: &DrawingArea<SVGBackend<'_>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    m: &Mission,
    px_per_km: f64,
) -> Res<()> {
    let km = 1e-3;
    let rpx = |r: f64| (r * km * px_per_km).round().max(1.0) as i32;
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
    Ok(())
}

/// The trajectories, then each vehicle's AAR box and initial point.
fn paths_and_vehicles(
    pa: &DrawingArea<SVGBackend<'_>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    m: &Mission,
    series: &[Series],
    px_per_km: f64,
) -> Res<()> {
    let km = 1e-3;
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
    Ok(())
}

/// Radars, targets and the obstacles' names (last, so nothing hides them).
fn marks(
    pa: &DrawingArea<SVGBackend<'_>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    m: &Mission,
) -> Res<()> {
    let km = 1e-3;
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
    Ok(())
}

/// The legend panel: every glyph of the view and the mission's limits.
fn legend(right: &Area, m: &Mission, series: &[Series]) -> Res<()> {
    let mut items = vehicle_items(series, false);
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
        draw_glyph(right, it.glyph, x, y)?;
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
    Ok(())
}
