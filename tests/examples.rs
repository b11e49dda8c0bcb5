//! The worked examples build and run as part of the tests: each user term
//! solved through the library pipeline by every backend, refined, and
//! verified on the fine grid.

#[path = "../examples/terrain_clearance.rs"]
#[allow(dead_code)]
mod terrain_clearance;

#[path = "../examples/speed_floor.rs"]
#[allow(dead_code)]
mod speed_floor;

#[path = "../examples/load_cost.rs"]
#[allow(dead_code)]
mod load_cost;

#[path = "../examples/vertical_separation.rs"]
#[allow(dead_code)]
mod vertical_separation;

#[path = "../examples/profile_terms.rs"]
#[allow(dead_code)]
mod profile_terms;

mod common;

const S1: &str = "scenarios/scenario1.json";

fn backends() -> Vec<&'static str> {
    ctp::solvers::available_backends()
}

#[test]
fn terrain_clearance_holds_between_collocation_points_for_every_backend() {
    for b in backends() {
        let r = terrain_clearance::run(S1, b).unwrap_or_else(|e| panic!("{b}: {e}"));
        assert!(
            r.refinement_points > 0,
            "{b}: the clearance needed refinement"
        );
    }
}

#[test]
fn speed_floor_caps_the_altitude_for_every_backend() {
    for b in backends() {
        speed_floor::run(S1, b).unwrap_or_else(|e| panic!("{b}: {e}"));
    }
}

#[test]
fn load_cost_enters_the_objective_for_every_backend() {
    for b in backends() {
        let r = load_cost::run(S1, b).unwrap_or_else(|e| panic!("{b}: {e}"));
        if b == "sqp" {
            check_names_the_rust_term_it_cannot_run(&r);
        }
    }
}

/// `ctp check` of a solution of the Rust cost term `load`: everything the
/// scenario declares is checked, the term is named as not checked (exit
/// 3), its cost enters the objective comparison as the file records it; a
/// wrong objective still fails (exit 1), and without the file's record of
/// the costs the objective is not compared either.
fn check_names_the_rust_term_it_cannot_run(r: &ctp::pipeline::SolveReport) {
    let d = common::tmp("check-rust-term");
    let file = ctp::output::solution_file(r);
    let check_with = |name: &str, f: &ctp::model::solution::SolutionFile, extra: &[&str]| {
        let path = d.join(name);
        f.save(&path).unwrap();
        let mut args = vec!["check", S1, path.to_str().unwrap()];
        args.extend_from_slice(extra);
        common::ctp(&args)
    };
    let check = |name: &str, f: &ctp::model::solution::SolutionFile| check_with(name, f, &[]);
    let o = check_with("load.json", &file, &["--json"]);
    assert_eq!(o.status.code(), Some(3), "{}", common::text(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["unchecked_terms"], serde_json::json!(["load"]));
    let o = check("load.json", &file);
    let t = common::text(&o);
    assert_eq!(o.status.code(), Some(3), "{t}");
    assert!(
        t.contains("not checked: term `load` is Rust code of another program"),
        "{t}"
    );
    assert!(
        t.contains("of the unchecked terms, as the file records them"),
        "{t}"
    );
    assert!(
        t.contains("check holds for everything checked; not checked: term(s) `load`"),
        "{t}"
    );
    let load = load_cost::load_of(r);
    assert!(
        t.contains(&format!("+ {load:.6} of the unchecked terms")),
        "{t}"
    );

    let mut wrong = file.clone();
    wrong.objective *= 1.01;
    let o = check("wrong-objective.json", &wrong);
    assert_eq!(o.status.code(), Some(1), "{}", common::text(&o));
    assert!(common::text(&o).contains("objective: the file says"));

    let mut bare = file.clone();
    bare.extra.remove("check");
    let o = check("no-record.json", &bare);
    let t = common::text(&o);
    assert_eq!(o.status.code(), Some(3), "{t}");
    assert!(
        t.contains("not compared: the file records no costs by term"),
        "{t}"
    );
    assert!(
        t.contains("not checked: term(s) `load` and the objective"),
        "{t}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn vertical_separation_holds_at_every_common_time_for_every_backend() {
    for b in backends() {
        vertical_separation::run("scenarios/crossing.json", b)
            .unwrap_or_else(|e| panic!("{b}: {e}"));
    }
}

#[test]
fn profile_terms_example_runs() {
    profile_terms::run("scenarios/scenario2.json").expect("the profiling example runs");
}
