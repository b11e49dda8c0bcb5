//! Ordinary but degenerate geometry: straight-line starts exactly along an
//! axis, through an obstacle's centre, head-on and three-way crossings at
//! one moment. Every term is finite with finite derivatives there (squared
//! distance forms, half-angle atan2), so every backend solves each case
//! from ctp's own start and the result passes the fine-grid check.

use ctp::model::scenario::Scenario;
use ctp::pipeline::{solve, SolveOptions};

fn case(name: &str) -> Scenario {
    let path = format!(
        "{}/tests/degenerate/{name}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    Scenario::load(path).unwrap()
}

fn solves_everywhere(name: &str) {
    let sc = case(name);
    for b in ctp::solvers::available_backends() {
        let r = solve(
            &sc,
            &SolveOptions {
                solver: b.into(),
                ..SolveOptions::default()
            },
        )
        .unwrap_or_else(|e| panic!("{name} {b}: {e}"));
        assert!(r.success(), "{name} {b}: {}", r.verdict());
        assert!(
            r.check.min_separation_m >= sc.safety_radius - 0.01,
            "{name} {b}: separation {}",
            r.check.min_separation_m
        );
    }
}

#[test]
fn due_north_start() {
    solves_everywhere("due_north");
}

#[test]
fn start_line_through_a_no_fly_zone_centre() {
    solves_everywhere("nofly_centre");
}

#[test]
fn head_on_on_one_line() {
    solves_everywhere("head_on");
}

#[test]
fn three_way_crossing_at_one_point() {
    solves_everywhere("three_way");
}
