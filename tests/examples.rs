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
        load_cost::run(S1, b).unwrap_or_else(|e| panic!("{b}: {e}"));
    }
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
