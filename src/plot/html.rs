//! One self-contained HTML page of a solution: the interactive 3-D scene
//! (rotate, zoom, hover for time, speed, altitude and margins), the time
//! histories with every term's bounds, radar exposure and the terminal
//! conditions. It draws with plotly.js (MIT), vendored under
//! `assets/plotly/` and inlined, so the page needs no network; the data
//! goes in as one JSON object and `assets/report.js` lays it out.
//!
//! The page is deterministic: the same input gives the same bytes.

use super::terms::{self, TermTraces};
use super::{sample_all, PlotInput, Series, DEG};
use crate::CtpError;
use serde_json::{json, Value};
use std::path::Path;

/// plotly.js, minified (version and checksum in docs/figures.md).
const PLOTLY: &str = include_str!("../../assets/plotly/plotly.min.js");
/// The page's own script: reads `CTP_DATA`, draws the figures.
const REPORT_JS: &str = include_str!("../../assets/report.js");
/// Its style sheet.
const REPORT_CSS: &str = include_str!("../../assets/report.css");

/// Every `STRIDE`-th sample goes into the page (and the last).
const STRIDE: usize = 2;

/// A number rounded to `d` decimals (JSON null when not finite).
fn r(x: f64, d: i32) -> Value {
    if !x.is_finite() {
        return Value::Null;
    }
    let p = 10f64.powi(d);
    Value::from((x * p).round() / p)
}

/// Picked samples of a column, rounded.
fn col(v: &[f64], d: i32) -> Value {
    let n = v.len();
    Value::Array(
        v.iter()
            .enumerate()
            .filter(|(k, _)| k % STRIDE == 0 || k + 1 == n)
            .map(|(_, &x)| r(x, d))
            .collect(),
    )
}

fn hex(c: plotters::style::RGBColor) -> String {
    format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2)
}

/// Distance (m) from each sample of vehicle `a` to the nearest other
/// aircraft still flying at that time (infinite when none is).
fn nearest(input: &PlotInput, series: &[Series], a: usize) -> Vec<f64> {
    let g = input.mission.g;
    series[a]
        .t
        .iter()
        .zip(&series[a].pos)
        .map(|(&t, p)| {
            input
                .trajectories
                .iter()
                .enumerate()
                .filter(|(b, tr)| *b != a && t <= tr.duration)
                .map(|(_, tr)| {
                    let q = tr.state(t / tr.duration, g).pos;
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
                })
                .fold(f64::INFINITY, f64::min)
        })
        .collect()
}

fn vehicles(input: &PlotInput, series: &[Series], tr: &TermTraces) -> Value {
    let m = input.mission;
    let undefined = super::time::NH_UNDEFINED;
    Value::Array(
        series
            .iter()
            .enumerate()
            .map(|(a, s)| {
                let j = m.vehicles.iter().position(|v| v.name == s.name);
                let km = |k: usize| -> Vec<f64> { s.pos.iter().map(|p| p[k] * 1e-3).collect() };
                let mu: Vec<f64> =
                    s.mu.iter()
                        .zip(&s.n_h)
                        .map(|(&mu, &nh)| if nh < undefined { f64::NAN } else { mu })
                        .collect();
                let clearance: Vec<f64> = j
                    .and_then(|j| tr.clearance.get(j))
                    .map_or_else(Vec::new, |c| c.0.iter().map(|v| v * 1e-3).collect());
                let near: Vec<f64> = nearest(input, series, a)
                    .into_iter()
                    .map(|d| d * 1e-3)
                    .collect();
                let exposure = tr.exposure.get(a);
                json!({
                    "name": s.name,
                    "color": hex(s.color),
                    "T": r(s.duration, 3),
                    "t": col(&s.t, 3),
                    "x": col(&km(0), 4),
                    "y": col(&km(1), 4),
                    "h": col(&km(2), 4),
                    "v": col(&s.v, 2),
                    "gamma": col(&s.gamma, 3),
                    "psi": col(&s.psi, 3),
                    "mu": col(&mu, 3),
                    "n_x": col(&s.n_x, 4),
                    "n_h": col(&s.n_h, 4),
                    "clearance": col(&clearance, 4),
                    "nearest": col(&near, 4),
                    "prd": exposure.map_or(Value::Null, |e| col(&e.total, 5)),
                    "pd": exposure.map_or(Value::Null, |e| {
                        Value::Array(e.per_radar.iter().map(|p| col(p, 5)).collect())
                    }),
                    "mean_prd": exposure.map_or(Value::Null, |e| r(e.mean, 5)),
                })
            })
            .collect(),
    )
}

fn scene(input: &PlotInput) -> Value {
    let m = input.mission;
    let km = |p: &[f64]| -> Vec<Value> { p.iter().map(|x| r(x * 1e-3, 4)).collect() };
    json!({
        "threats": m.threats.iter().map(|t| json!({
            "name": t.name, "c": km(&t.center), "r": r(t.radius * 1e-3, 4)
        })).collect::<Vec<_>>(),
        "zones": m.no_fly_zones.iter().map(|z| json!({
            "name": z.name, "c": km(&z.center), "r": r(z.radius * 1e-3, 4)
        })).collect::<Vec<_>>(),
        "radars": m.radars.iter().map(|(n, rd)| json!({
            "name": n, "p": km(&rd.position)
        })).collect::<Vec<_>>(),
        "targets": m.vehicles.iter().map(|v| json!({
            "name": v.target_name, "p": km(&v.target)
        })).collect::<Vec<_>>(),
        "aar": m.vehicles.iter().map(|v| json!({
            "name": v.name, "c": km(&v.aar_center), "hw": km(&m.release.half_widths)
        })).collect::<Vec<_>>(),
        "area": [km(&m.area[0]), km(&m.area[1])],
    })
}

/// Bounds drawn on the quantity plots: Table 1 and the scenario's terms.
fn limits(input: &PlotInput, tr: &TermTraces) -> Value {
    let l = &input.mission.limits;
    let user: Vec<Value> = tr
        .bounds
        .iter()
        .map(|b| {
            json!({"q": quantity_key(b.quantity), "label": b.label, "lo": r(b.lo, 6), "hi": r(b.hi, 6)})
        })
        .collect();
    let arrivals: Vec<Value> = tr
        .arrivals
        .iter()
        .map(|a| {
            json!({
                "q": quantity_key(a.quantity), "label": a.label, "vehicle": a.vehicle, "t": r(a.t, 3),
                "value": r(a.value, 6), "lo": r(a.lo, 6), "hi": r(a.hi, 6)
            })
        })
        .collect();
    json!({
        "table1": {
            "h": [l.h[0], l.h[1]],
            "v": [l.v[0], l.v[1]],
            "gamma": [r(l.gamma[0] * DEG, 6), r(l.gamma[1] * DEG, 6)],
            "mu": [r(l.mu[0] * DEG, 6), r(l.mu[1] * DEG, 6)],
            "n_x": [l.n_x[0], l.n_x[1]],
            "n_h": [l.n_h[0], l.n_h[1]],
        },
        "user": user,
        "arrivals": arrivals,
    })
}

fn quantity_key(q: terms::Quantity) -> &'static str {
    use terms::Quantity as Q;
    match q {
        Q::H => "h",
        Q::V => "v",
        Q::Gamma => "gamma",
        Q::Mu => "mu",
        Q::NX => "n_x",
        Q::NH => "n_h",
    }
}

fn row_panels(panels: &[terms::RowPanel]) -> Value {
    Value::Array(
        panels
            .iter()
            .map(|p| {
                json!({
                    "label": p.label, "unit": p.unit, "lo": r(p.lo, 6), "hi": r(p.hi, 6),
                    "curves": p.curves.iter().map(|(n, i, pts)| {
                        let t: Vec<f64> = pts.iter().map(|q| q.0).collect();
                        let v: Vec<f64> = pts.iter().map(|q| q.1).collect();
                        json!({"name": n, "index": i, "t": col(&t, 3), "v": col(&v, 5)})
                    }).collect::<Vec<_>>(),
                })
            })
            .collect(),
    )
}

fn separation(input: &PlotInput) -> Value {
    let g = input.mission.g;
    let trs = input.trajectories;
    let n = super::SAMPLES;
    let mut out = Vec::new();
    for j in 0..trs.len() {
        for k in j + 1..trs.len() {
            let t_end = trs[j].duration.min(trs[k].duration);
            let (mut t, mut d) = (Vec::with_capacity(n), Vec::with_capacity(n));
            for i in 0..n {
                let ti = t_end * i as f64 / (n - 1) as f64;
                let a = trs[j].state(ti / trs[j].duration, g).pos;
                let b = trs[k].state(ti / trs[k].duration, g).pos;
                t.push(ti);
                d.push(
                    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
                        * 1e-3,
                );
            }
            out.push(json!({
                "name": format!("{} – {}", trs[j].name, trs[k].name),
                "t": col(&t, 3), "d": col(&d, 4)
            }));
        }
    }
    Value::Array(out)
}

fn terminal(input: &PlotInput, tr: &TermTraces) -> Value {
    let m = input.mission;
    let tol = ctp_model::verify::CheckOptions::for_mission(m).tolerance;
    Value::Array(
        tr.terminal
            .iter()
            .map(|l| {
                let t = tol * l.scale;
                json!({
                    "vehicle": m.vehicles.get(l.vehicle).map_or("?", |v| v.name.as_str()),
                    "row": l.row, "value": r(l.value, 6), "lo": r(l.lo, 6), "hi": r(l.hi, 6),
                    "unit": l.unit,
                    "holds": l.value >= l.lo - t && l.value <= l.hi + t,
                })
            })
            .collect(),
    )
}

/// The data object of the page.
pub fn page_data(input: &PlotInput) -> Value {
    let series = sample_all(input);
    let tr = terms::trace(input.mission, input.terms, input.trajectories, &series);
    let m = input.mission;
    json!({
        "name": m.name,
        "d_safe_km": r(m.safety_radius * 1e-3, 4),
        "w_r": m.weights[1],
        "nh_undefined": super::time::NH_UNDEFINED,
        "vehicles": vehicles(input, &series, &tr),
        "scene": scene(input),
        "limits": limits(input, &tr),
        "path_terms": row_panels(&tr.path),
        "pair_terms": row_panels(&tr.pair),
        "terminal": terminal(input, &tr),
        "separation": separation(input),
        "radars": m.radars.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>(),
    })
}

/// The whole page as text.
pub fn page(input: &PlotInput) -> String {
    let data = serde_json::to_string(&page_data(input))
        .expect("page data serializes")
        // nothing in the data may close the script element
        .replace('<', "\\u003c");
    let title = html_escape(&format!("{}: ctp solution", input.mission.name));
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{title}</title>\n<style>\n{REPORT_CSS}</style>\n<script>\n{PLOTLY}\n</script>\n</head>\n<body>\n<h1>{title}</h1>\n<div id=\"ctp-report\"></div>\n<script>\nconst CTP_DATA = {data};\n</script>\n<script>\n{REPORT_JS}</script>\n</body>\n</html>\n"
    )
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Write the page to `path` (its directory created if missing).
pub fn write_html(input: &PlotInput, path: &Path) -> Result<(), CtpError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| CtpError::Io {
            path: dir.display().to_string(),
            source,
        })?;
    }
    std::fs::write(path, page(input)).map_err(|source| CtpError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// One static HTML page of a report (`ctp compare`, `ctp suite`): its
/// markdown (tables included) rendered, then each SVG figure inlined, with
/// a title. No script and no network; the same input gives the same
/// bytes.
pub fn report_page(title: &str, markdown: &str, figures: &[(String, String)]) -> String {
    use pulldown_cmark::{html, Options, Parser};
    let mut body = String::new();
    html::push_html(&mut body, Parser::new_ext(markdown, Options::ENABLE_TABLES));
    let mut figs = String::new();
    for (caption, svg) in figures {
        // the SVG's own XML declaration may not stand inside HTML
        let svg = svg
            .trim_start()
            .strip_prefix("<?xml")
            .and_then(|s| s.split_once("?>").map(|x| x.1.trim_start()))
            .unwrap_or(svg);
        figs.push_str(&format!(
            "<figure>\n{svg}\n<figcaption>{}</figcaption>\n</figure>\n",
            html_escape(caption)
        ));
    }
    let title = html_escape(title);
    // the markdown's own top heading, else the title
    let h1 = if markdown.trim_start().starts_with("# ") {
        String::new()
    } else {
        format!("<h1>{title}</h1>\n")
    };
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>{title}</title>\n<style>\n{REPORT_CSS}</style>\n</head>\n<body>\n{h1}{body}{figs}</body>\n</html>\n"
    )
}

/// Write [`report_page`] of `markdown` and the SVG files `svgs` (read
/// from disk, captioned by file name) to `path`.
pub fn write_report_page(
    path: &Path,
    title: &str,
    markdown: &str,
    svgs: &[std::path::PathBuf],
) -> Result<(), CtpError> {
    let mut figures = Vec::new();
    for p in svgs {
        let svg = std::fs::read_to_string(p).map_err(|source| CtpError::Io {
            path: p.display().to_string(),
            source,
        })?;
        let name = p
            .file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned());
        figures.push((name, svg));
    }
    std::fs::write(path, report_page(title, markdown, &figures)).map_err(|source| CtpError::Io {
        path: path.display().to_string(),
        source,
    })
}
