//! The figures as a person sees them: every term drawn, the SVGs rendered
//! by `rsvg-convert` and the HTML page by headless Chromium (screenshot
//! with many colours, no console error, the page's script ran to the
//! end). Scenario 1 with four terms of its own and the straight-line
//! initial guess (no solve).

use ctp::model::scenario::Scenario;
use ctp::model::{Mission, Trajectory};
use ctp::pipeline::{all_terms, problem4, SolveOptions};
use ctp::plot::html::{page, report_page, write_html};
use ctp::plot::{write_plots, PlotInput};
use ctp_model::declare::TermSet;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Scenario 1 with a ceiling, a climb-rate path term, a pairwise vertical
/// separation and a terminal altitude bound.
fn scenario() -> (Scenario, Mission, TermSet, Vec<Trajectory>) {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/scenario1.json"
    ))
    .unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["terms"] = serde_json::json!([
        {"name": "ceiling", "kind": "path", "expr": "h", "upper": 6000, "units": "m"},
        {"name": "climb", "kind": "path", "expr": "vh", "lower": -120, "upper": 120, "units": "m/s"},
        {"name": "vsep", "kind": "pairwise", "expr": "abs(a.h - b.h)", "lower": 0, "units": "m"},
        {"name": "low_arrival", "kind": "terminal", "expr": "h", "upper": 4000, "units": "m"}
    ]);
    let sc = Scenario::from_json_str(&v.to_string()).expect("scenario with terms");
    let mission = Mission::from_scenario(&sc);
    let terms = all_terms(&sc, &mission, &SolveOptions::default()).expect("terms");
    let traj = problem4(&sc, &SolveOptions::default())
        .expect("problem 4")
        .initial_guess();
    (sc, mission, terms, traj)
}

fn temp_dir(tag: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let d = std::env::temp_dir().join(format!("ctp-fig-{tag}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Whether `prog` runs (`--version`).
fn have(prog: &str) -> bool {
    Command::new(prog)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Width, height and the number of distinct RGBA colours of a PNG.
fn png_colours(path: &Path) -> (u32, u32, usize) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut dec = png::Decoder::new(std::io::BufReader::new(file));
    dec.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = dec.read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size().expect("size")];
    let info = reader.next_frame(&mut buf).expect("png frame");
    let ch = info.color_type.samples();
    let mut seen = std::collections::HashSet::new();
    for px in buf[..info.buffer_size()].chunks(ch) {
        let mut c = [255u8; 4];
        c[..ch].copy_from_slice(px);
        seen.insert(c);
    }
    (info.width, info.height, seen.len())
}

#[test]
fn every_term_is_on_a_figure() {
    let (_, mission, terms, traj) = scenario();
    let input = PlotInput {
        mission: &mission,
        trajectories: &traj,
        histories: &[],
        terms: Some(&terms),
    };
    let dir = temp_dir("terms");
    write_plots(&input, &dir).expect("plots");
    // the ceiling reads h: a line on the altitude plot, no panel of its own
    let alt = read(&dir, "altitude.svg");
    assert!(
        alt.contains("ceiling ≤ 6000 m"),
        "ceiling on the altitude plot"
    );
    assert!(alt.contains("scenario term bounds"));
    // the terminal altitude rows (built-in AAR box and the user's) at arrival
    assert!(alt.contains("at arrival (bar: terminal bounds)"));
    // terminal speed and flight-path angle at arrival on the states plot
    assert!(read(&dir, "states.svg").contains("at arrival (bar: terminal bounds)"));
    let t = read(&dir, "terms.svg");
    for s in [
        "obstacle clearance (km)",
        "climb (m/s)",
        "vsep (m)",
        "pairwise, over the common time of each pair",
        "UCAV1 – UCAV2",
        "terminal conditions at arrival",
        "terminal.heading",
        "terminal.x",
    ] {
        assert!(t.contains(s), "terms.svg lacks {s}");
    }
    assert!(
        !t.contains("ceiling"),
        "the ceiling is on the altitude plot"
    );
    assert!(
        !t.contains("low_arrival"),
        "h at arrival is on the altitude plot"
    );
    let e = read(&dir, "exposure.svg");
    for s in [
        "P_d RD1",
        "P_d RD2",
        "P_d RD3",
        "all radars",
        "UCAV2 detection P",
    ] {
        assert!(e.contains(s), "exposure.svg lacks {s}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn static_figures_render_with_rsvg_convert() {
    if !have("rsvg-convert") {
        eprintln!("SKIPPED: rsvg-convert not found (Debian librsvg2-bin; .ci/setup installs it)");
        return;
    }
    let (_, mission, terms, traj) = scenario();
    let input = PlotInput {
        mission: &mission,
        trajectories: &traj,
        histories: &[],
        terms: Some(&terms),
    };
    let dir = temp_dir("rsvg");
    for svg in write_plots(&input, &dir).expect("plots") {
        let (w, h, colours) = rsvg(&svg);
        assert!(w >= 800 && h >= 500, "{}: {w}x{h}", svg.display());
        // text, curves in several colours, antialiasing: far from blank
        assert!(colours > 50, "{}: only {colours} colours", svg.display());
    }
    // the suite's performance profile: two backends, one with worse optima
    let svg = dir.join("profile.svg");
    std::fs::write(
        &svg,
        ctp::suite::profile_svg(&profile(), "profile").unwrap(),
    )
    .unwrap();
    let (w, h, colours) = rsvg(&svg);
    assert_eq!((w, h), (720, 440));
    assert!(colours > 50, "profile: only {colours} colours");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `svg` rendered to a PNG next to it by rsvg-convert: its width, height
/// and number of colours.
fn rsvg(svg: &Path) -> (u32, u32, usize) {
    let png = svg.with_extension("png");
    let out = Command::new("rsvg-convert")
        .arg(svg)
        .arg("-o")
        .arg(&png)
        .output()
        .expect("rsvg-convert runs");
    assert!(
        out.status.success(),
        "{}: {}",
        svg.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    png_colours(&png)
}

/// A performance profile of two backends over four cases; the second
/// backend has a worse optimum (its dotted curve differs).
fn profile() -> ctp::suite::Profile {
    use ctp::suite::{Curve, Profile};
    let curve = |backend: &str, points: &[(f64, f64)]| Curve {
        backend: backend.into(),
        points: points.to_vec(),
    };
    let sqp = curve("sqp", &[(1.0, 0.5), (2.0, 0.75)]);
    let alm = curve("alm", &[(1.0, 0.25), (3.0, 0.5)]);
    Profile {
        metric: "time".into(),
        problems: 4,
        converged_curves: vec![sqp.clone(), curve("alm", &[(1.0, 0.5), (3.0, 0.75)])],
        curves: vec![sqp, alm],
        max_ratio: 3.0,
    }
}

#[test]
fn html_page_is_self_contained_and_deterministic() {
    let (_, mission, terms, traj) = scenario();
    let input = PlotInput {
        mission: &mission,
        trajectories: &traj,
        histories: &[],
        terms: Some(&terms),
    };
    let a = page(&input);
    assert_eq!(a, page(&input), "same input, same page");
    assert!(a.starts_with("<!DOCTYPE html>"));
    assert!(a.contains("plotly.js v4.3.1"), "plotly inlined");
    // nothing is fetched: no external script, style or link outside the
    // inlined library (whose own text names web sites for its map layers)
    let lib_start = a.find("<script>").expect("library script");
    let lib_end = lib_start + a[lib_start..].find("</script>").expect("closed");
    assert!(a[lib_start..lib_end].contains("plotly.js v4.3.1"));
    let own = format!("{}{}", &a[..lib_start], &a[lib_end..]);
    for s in [
        "<script src",
        "<link",
        "src=\"http",
        "href=\"http",
        "@import",
        "fetch(",
    ] {
        assert!(!own.contains(s), "page refers to {s}");
    }
    assert!(a.contains("\"name\":\"ceiling\"") || a.contains("\"label\":\"ceiling\""));
}

/// Chromium's flags for a headless run that touches no network or profile.
fn chromium_args(profile: &Path) -> Vec<String> {
    [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        // software WebGL for the 3-D scene (the page is our own file)
        "--enable-unsafe-swiftshader",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=20000",
        "--hide-scrollbars",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([format!("--user-data-dir={}", profile.display())])
    .collect()
}

#[test]
fn html_page_draws_in_headless_chromium() {
    let Some(chromium) = ["chromium", "chromium-browser"]
        .into_iter()
        .find(|p| have(p))
    else {
        eprintln!("SKIPPED: chromium not found (Debian chromium; .ci/setup installs it)");
        return;
    };
    let (_, mission, terms, traj) = scenario();
    let input = PlotInput {
        mission: &mission,
        trajectories: &traj,
        histories: &[],
        terms: Some(&terms),
    };
    let dir = temp_dir("chromium");
    let html = dir.join("page.html");
    write_html(&input, &html).expect("page");
    let shot = dir.join("shot.png");
    let out = Command::new(chromium)
        .args(chromium_args(&dir.join("profile")))
        .arg(format!("--screenshot={}", shot.display()))
        .arg("--window-size=1400,1800")
        .arg(format!("file://{}", html.display()))
        .output()
        .expect("chromium runs");
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "chromium failed:\n{log}");
    for bad in [
        "Uncaught",
        "WebGL is not supported",
        "ReferenceError",
        "TypeError",
    ] {
        assert!(!log.contains(bad), "console error `{bad}`:\n{log}");
    }
    // the page's script ran to its end: 1 scene + 7 quantities +
    // separation + clearance + climb + vsep + 2 exposure = 14 figures
    assert!(
        log.contains("ctp-report: drawn 14 figures"),
        "the page did not finish drawing:\n{log}"
    );
    let (w, h, colours) = png_colours(&shot);
    assert_eq!((w, h), (1400, 1800));
    // a blank or error page has a handful of colours; the scene and plots
    // (shaded surfaces, antialiased curves) have thousands
    assert!(colours > 1000, "screenshot has only {colours} colours");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn report_page_renders_tables_and_inlines_profiles() {
    let md = "# Suite `ci`\n\n| backend | solved |\n|---|---:|\n| sqp | 12 |\n| a<b | 1 |\n";
    let svg = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg width=\"10\" height=\"10\" xmlns=\"http://www.w3.org/2000/svg\"><text>time</text></svg>";
    let p = report_page(
        "ctp suite ci",
        md,
        &[("profile-time.svg".into(), svg.into())],
    );
    assert_eq!(
        p,
        report_page(
            "ctp suite ci",
            md,
            &[("profile-time.svg".into(), svg.into())]
        )
    );
    assert!(p.contains("<title>ctp suite ci</title>"));
    assert!(p.contains("<h1>Suite <code>ci</code></h1>"), "{p}");
    assert_eq!(p.matches("<h1>").count(), 1, "one top heading");
    assert!(p.contains("<table>") && p.contains("<td>sqp</td>"), "{p}");
    assert!(p.contains("a&lt;b"), "cells escaped");
    assert!(
        p.contains("<figure>\n<svg"),
        "SVG inlined without its XML declaration"
    );
    assert!(!p.contains("<?xml"));
    assert!(p.contains("<figcaption>profile-time.svg</figcaption>"));
    assert!(!p.contains("<script"), "a report page has no script");
}
