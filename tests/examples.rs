//! The worked examples build and run as part of the tests.

#[path = "../examples/terrain_clearance.rs"]
#[allow(dead_code)]
mod terrain_clearance;

#[path = "../examples/profile_terms.rs"]
#[allow(dead_code)]
mod profile_terms;

#[test]
fn terrain_clearance_example_runs() {
    terrain_clearance::run("scenarios/scenario1.json")
        .expect("the terrain-clearance example solves");
}

#[test]
fn profile_terms_example_runs() {
    profile_terms::run("scenarios/scenario2.json").expect("the profiling example runs");
}
