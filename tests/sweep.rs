//! The independent continuous sweep (`ctp_model::sweep`) on a few small
//! lanes and crossing fleets, through the suite machinery that
//! `suites/continuous*.json` use: a solution the check verifies must have
//! no row violated by more than the check's tolerance anywhere between its
//! samples, and the report must say so per run.

use ctp::pipeline::{solve, SolveOptions};
use ctp::solvers::Registry;
use ctp::suite::{append_record, finish, run_one, Spec, RESULTS_FILE};

mod common;

const SPEC: &str = r#"{
  "name": "sweep-ci",
  "backends": ["sqp"],
  "settings": {"time_limit_s": 30, "max_iter": 300, "sweep": 200},
  "generated": [
    {"name": "lanes", "layout": "lanes", "vehicles": 2, "seeds": 1, "collocation": 25, "control_points": 12},
    {"name": "crossing", "layout": "crossing", "vehicles": [2, 4], "seeds": 1, "collocation": 25, "control_points": 12}
  ]
}"#;

#[test]
fn verified_solutions_of_small_fleets_have_no_continuous_violation() {
    let reg = Registry::builtin();
    let spec = Spec::parse(SPEC, "sweep-ci.json", std::path::Path::new("."), &reg).unwrap();
    assert_eq!(spec.runs.len(), 3);
    let dir = common::tmp("suite");
    let mut verified = 0;
    for run in &spec.runs {
        let rec = run_one(run, &reg);
        let sw = rec
            .sweep
            .as_ref()
            .unwrap_or_else(|| panic!("{}: no sweep: {}", run.case, rec.message));
        // every path row of every vehicle and the separation of every pair
        assert!(
            sw.rows
                .iter()
                .any(|r| r.kind == "pair" && r.term == "separation"),
            "{}: {:?}",
            run.case,
            sw.rows
        );
        assert!(sw.certified_rows > 0 && sw.sampled_rows > 0, "{sw:?}");
        assert!(
            !rec.sweep_missed(),
            "{}: the check holds but the sweep finds {:.3e} at {:?}",
            run.case,
            sw.worst_violation,
            sw.worst
        );
        if rec.check_holds == Some(true) {
            verified += 1;
        }
        append_record(&dir.join(RESULTS_FILE), &rec).unwrap();
    }
    assert!(verified >= 2, "too few verified runs to test anything");
    finish(&spec, &dir).unwrap();
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        md.contains("## Continuous sweep (independent)") && md.contains("0 of 3 swept runs missed"),
        "{md}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_sweep_finds_a_violation_between_the_samples_of_the_crossing_start() {
    // the bundled crossing scenario solved with collision rows at the
    // collocation points only (no refinement): the aircraft pass closer
    // than d_safe between them; the sweep and the check must agree that
    // the run is violated, and the sweep's separation violation is at least
    // the check's
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/crossing.json");
    let sc = ctp::model::scenario::Scenario::load(path).unwrap();
    let opts = SolveOptions {
        refine: false,
        ..SolveOptions::default()
    };
    let r = solve(&sc, &opts).unwrap();
    let terms = ctp::pipeline::all_terms(&sc, &r.mission, &opts).unwrap();
    let mut o = ctp::model::sweep::SweepOptions::for_mission(&r.mission);
    o.collocation_intervals = r.check.collocation_intervals;
    let sw = ctp::model::sweep::sweep(&r.mission, &terms, &r.trajectories, &o);
    let sep = sw.rows.iter().find(|x| x.term == "separation").unwrap();
    assert!(sep.violation > 1e-4, "{sep:?}");
    assert!(!r.check.holds());
    let d_check = sc.safety_radius - r.check.min_separation_m;
    assert!(
        sep.violation * 1000.0 >= d_check - 1e-6,
        "sweep {} m, check {d_check} m",
        sep.violation * 1000.0
    );
}
