//! The SVG figures of scenario 1 with the straight-line initial guess.

use ctp::model::scenario::Scenario;
use ctp::model::{Mission, Trajectory};
use ctp::pipeline::{problem4, SolveOptions};
use ctp::plot::{write_plots, PlotInput};
use ctp::solvers::IterRecord;
use std::path::{Path, PathBuf};

fn scenario1() -> (Mission, Vec<Trajectory>) {
    let sc = Scenario::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/scenario1.json"
    ))
    .expect("scenario 1 loads");
    let mission = Mission::from_scenario(&sc);
    let traj = problem4(&sc, &SolveOptions::default())
        .expect("problem 4")
        .initial_guess();
    (mission, traj)
}

fn history() -> Vec<(String, Vec<IterRecord>)> {
    let rec = |iter: usize, p: f64, d: f64| IterRecord {
        iter,
        objective: 1.0 / (iter + 1) as f64,
        primal_infeasibility: p,
        dual_infeasibility: d,
        step_length: if iter == 0 { 0.0 } else { 1.0 },
        penalty: 10.0,
        elapsed_s: 0.1 * iter as f64,
    };
    vec![
        (
            "sqp".to_string(),
            vec![
                rec(0, 3.0e3, 1.0e1),
                rec(1, 2.0e1, 3.0),
                rec(2, 1.0e-2, 1.0e-1),
                rec(3, 1.0e-7, 1.0e-5),
                rec(4, 0.0, 1.0e-9),
            ],
        ),
        (
            "alm".to_string(),
            vec![
                rec(0, 3.0e3, 1.0e1),
                rec(1, 5.0e2, 8.0),
                rec(2, 1.0, 2.0e-1),
                rec(3, 1.0e-4, 0.0),
            ],
        ),
    ]
}

fn temp_dir(tag: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    std::env::temp_dir().join(format!("ctp-plot-{tag}-{}-{nanos}", std::process::id()))
}

/// The contents of the `<text>` elements.
fn texts(svg: &str) -> Vec<String> {
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = t.split_once('>')?.1;
            Some(body.split("</text>").next()?.trim().to_string())
        })
        .collect()
}

/// Polylines of 100 points or more (curves, not limit lines or glyphs).
fn long_polylines(svg: &str) -> usize {
    svg.split("<polyline")
        .skip(1)
        .filter(|p| {
            p.split("points=\"")
                .nth(1)
                .and_then(|s| s.split('"').next())
                .map_or(0, |pts| pts.split_whitespace().count())
                >= 100
        })
        .count()
}

fn read(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

const FILES: [&str; 9] = [
    "top_view.svg",
    "view_3d.svg",
    "altitude.svg",
    "states.svg",
    "controls.svg",
    "separation.svg",
    "terms.svg",
    "exposure.svg",
    "convergence.svg",
];

#[test]
fn figures_of_scenario1_are_written_and_complete() {
    let (mission, traj) = scenario1();
    let hist = history();
    let input = PlotInput {
        mission: &mission,
        trajectories: &traj,
        histories: &hist,
        terms: None,
    };
    let dir = temp_dir("all");
    let written = write_plots(&input, &dir).expect("plots written");
    let names: Vec<String> = written
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, FILES);

    for f in FILES {
        let svg = read(&dir, f);
        assert!(svg.len() > 4_000, "{f} is only {} bytes", svg.len());
        assert!(svg.starts_with("<svg"), "{f} is not SVG");
        assert!(svg.trim_end().ends_with("</svg>"), "{f} is truncated");
        // Curves are polylines, labels are text elements.
        assert!(svg.contains("<polyline"), "{f} has no polyline");
        assert!(svg.contains("<text"), "{f} has no text");
    }

    let top = read(&dir, "top_view.svg");
    let n_obstacles = mission.threats.len() + mission.no_fly_zones.len();
    assert!(
        top.matches("<circle").count() >= 2 * n_obstacles,
        "threat / zone circles missing"
    );
    let labels = texts(&top);
    for name in [
        "TH1", "TH2", "TH3", "NF1", "NF2", "NF3", "RD1", "RD2", "RD3", "T1", "T2",
    ] {
        assert!(labels.iter().any(|l| l == name), "top view lacks {name}");
    }
    for t in &traj {
        let label = format!("{} (T = {:.1} s)", t.name, t.duration);
        assert!(labels.contains(&label), "top view lacks {label}");
    }
    // One trajectory polyline per vehicle.
    assert_eq!(long_polylines(&top), traj.len());
    assert!(top.contains("x (km"), "x axis label");
    assert!(top.contains("y (km"), "y axis label");
    // AAR boxes: one rectangle per vehicle (plus the legend glyphs).
    assert!(top.matches("<rect").count() >= 2 * mission.vehicles.len());

    for (f, labels) in [
        ("altitude.svg", &["altitude h (m)", "t (s)"][..]),
        (
            "states.svg",
            &[
                "speed v (m/s)",
                "flight-path angle γ (deg)",
                "heading ψ (deg)",
            ][..],
        ),
        (
            "controls.svg",
            &["bank angle μ (deg)", "n_x (g)", "n_h (g)"][..],
        ),
        ("separation.svg", &["distance (km)", "d_safe = 0.50 km"][..]),
        (
            "convergence.svg",
            &["primal infeasibility", "dual infeasibility", "sqp", "alm"][..],
        ),
    ] {
        let svg = read(&dir, f);
        for l in labels {
            assert!(svg.contains(l), "{f} lacks {l}");
        }
        if f != "convergence.svg" {
            assert!(svg.contains("UCAV1") && svg.contains("UCAV2"), "{f} legend");
        }
        if f != "convergence.svg" && f != "separation.svg" {
            // Dashed limit lines.
            assert!(svg.contains("limits (Table 1)"), "{f} limit legend");
        }
    }
    // The separation curve: the two straight lines start 7 km apart.
    let sep = read(&dir, "separation.svg");
    assert!(sep.contains("UCAV1 – UCAV2"), "pair label");

    // Same input, same bytes.
    let dir2 = temp_dir("again");
    write_plots(&input, &dir2).expect("plots written again");
    for f in FILES {
        assert_eq!(
            std::fs::read(dir.join(f)).unwrap(),
            std::fs::read(dir2.join(f)).unwrap(),
            "{f} differs between writes"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&dir2);
    // To look at the figures: CTP_PLOT_DIR=some/dir cargo test --test plot
    if let Some(keep) = std::env::var_os("CTP_PLOT_DIR") {
        write_plots(&input, Path::new(&keep)).expect("plots kept");
    }
}

#[test]
fn one_vehicle_and_no_history_skip_separation_and_convergence() {
    let (mission, traj) = scenario1();
    let input = PlotInput {
        mission: &mission,
        trajectories: &traj[..1],
        histories: &[],
        terms: None,
    };
    let dir = temp_dir("single");
    let written = write_plots(&input, &dir).expect("plots written");
    let names: Vec<String> = written
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        names,
        [
            "top_view.svg",
            "view_3d.svg",
            "altitude.svg",
            "states.svg",
            "controls.svg",
            "terms.svg",
            "exposure.svg"
        ]
    );
    assert!(!dir.join("separation.svg").exists());
    assert!(!dir.join("convergence.svg").exists());
    let top = read(&dir, "top_view.svg");
    assert!(top.contains("UCAV1 (T = "));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn non_finite_values_are_left_out_not_fatal() {
    let (mission, mut traj) = scenario1();
    // A NaN duration makes every speed, angle and load NaN (positions stay).
    traj[1].duration = f64::NAN;
    let hist = vec![(
        "sqp".to_string(),
        history()[0]
            .1
            .iter()
            .cloned()
            .map(|mut r| {
                r.dual_infeasibility = f64::INFINITY;
                r
            })
            .collect(),
    )];
    let input = PlotInput {
        mission: &mission,
        trajectories: &traj,
        histories: &hist,
        terms: None,
    };
    let dir = temp_dir("nan");
    let written = write_plots(&input, &dir).expect("plots written");
    assert_eq!(written.len(), FILES.len());
    for f in FILES {
        assert!(read(&dir, f).trim_end().ends_with("</svg>"), "{f}");
    }
    // UCAV2 has no finite time: only UCAV1 is drawn in each state panel,
    // both in the top view (positions are finite).
    assert_eq!(long_polylines(&read(&dir, "states.svg")), 3);
    assert_eq!(long_polylines(&read(&dir, "top_view.svg")), 2);
    assert!(read(&dir, "top_view.svg").contains("UCAV2 (T = NaN s)"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unwritable_directory_is_an_io_error() {
    let (mission, traj) = scenario1();
    let input = PlotInput {
        mission: &mission,
        trajectories: &traj,
        histories: &[],
        terms: None,
    };
    // A regular file where the directory should be.
    let file = temp_dir("file");
    std::fs::write(&file, b"not a directory").unwrap();
    let err = write_plots(&input, &file.join("sub")).expect_err("cannot create dir");
    assert!(
        matches!(err, ctp::CtpError::Io { ref path, .. } if path.contains("ctp-plot-file")),
        "{err}"
    );
    let _ = std::fs::remove_file(&file);
}

/// Render a solution file for a look at real trajectories:
/// `CTP_PLOT_SOLUTION=sol.json CTP_PLOT_DIR=out cargo test --test plot -- --ignored`
/// (scenario 1; the iteration histories of the file's stages are joined).
#[test]
#[ignore = "needs CTP_PLOT_SOLUTION (a scenario-1 solution file) and CTP_PLOT_DIR"]
fn render_solution_file() {
    let sol_path = std::env::var("CTP_PLOT_SOLUTION").expect("CTP_PLOT_SOLUTION");
    let out = std::env::var("CTP_PLOT_DIR").expect("CTP_PLOT_DIR");
    let sc = Scenario::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/scenario1.json"
    ))
    .unwrap();
    let mission = Mission::from_scenario(&sc);
    let sol = ctp::output::load_solution(&sc, &sol_path).expect("solution loads");
    let traj = ctp::output::trajectories(&mission, &sol);
    let stages = ctp::output::stage_histories(&sol).unwrap_or_default();
    let solver = sol
        .extra
        .get("solver")
        .and_then(|v| v.as_str())
        .unwrap_or("solver")
        .to_string();
    let hist = vec![(solver, stages.into_iter().flatten().collect::<Vec<_>>())];
    let input = PlotInput {
        mission: &mission,
        trajectories: &traj,
        histories: &hist,
        terms: None,
    };
    let written = write_plots(&input, Path::new(&out)).expect("plots written");
    assert!(written.len() >= 5);
}

/// Stages of one solve: the axis counts iterations like the solve (the sum
/// of the stages' last iteration numbers), a boundary at each stage start,
/// and a NaN (the ALM's iteration-0 dual infeasibility) is left out, not
/// fatal.
#[test]
fn convergence_counts_the_solves_iterations_and_marks_stages() {
    let rec = |iter: usize, d: f64| IterRecord {
        iter,
        objective: 1.0,
        primal_infeasibility: 1.0 / (iter + 1) as f64,
        dual_infeasibility: d,
        step_length: 1.0,
        penalty: 10.0,
        elapsed_s: 0.0,
    };
    let h: Vec<IterRecord> = [
        (0, f64::NAN),
        (1, 1e-2),
        (2, 1e-4),
        (0, f64::NAN),
        (1, 1e-5),
    ]
    .iter()
    .map(|&(i, d)| rec(i, d))
    .collect();
    let a = ctp::plot::stage_axis(&h);
    assert_eq!(a.stages.len(), 2);
    assert_eq!(a.boundaries, vec![2.0]);
    assert_eq!(a.total, 3);
    assert_eq!(a.stages[1][1].0, 3.0);
    let (mission, traj) = scenario1();
    let hist = vec![("alm".to_string(), h)];
    let dir = temp_dir("stages");
    let written = write_plots(
        &PlotInput {
            mission: &mission,
            trajectories: &traj,
            histories: &hist,
            terms: None,
        },
        &dir,
    )
    .unwrap();
    assert!(written.iter().any(|p| p.ends_with("convergence.svg")));
    let svg = read(&dir, "convergence.svg");
    assert!(svg.contains("alm (3 iterations, 2 stages)"), "legend");
    assert!(svg.contains("stage boundary"));
}
