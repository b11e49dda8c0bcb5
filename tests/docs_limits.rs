//! The documents agree with the code: the option table of every backend in
//! docs/options.md is the one `ctp_solvers::options` checks (whose default
//! column each backend's unit tests tie to its typed defaults), and the size
//! limits in docs/formats.md and scenarios/README.md are the ones scenario
//! validation enforces.

use ctp_model::scenario::limits;

#[test]
fn the_options_page_lists_every_backends_options_as_checked() {
    let r =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/options.md")).unwrap();
    let missing: Vec<String> = ["sqp", "alm", "ipopt"]
        .iter()
        .map(|b| (b, ctp_solvers::options::markdown(b)))
        .filter(|(_, t)| !r.contains(t.as_str()))
        .map(|(b, t)| format!("{b}:\n{t}"))
        .collect();
    assert!(
        missing.is_empty(),
        "docs/options.md lacks option tables; expected:\n{}",
        missing.join("\n")
    );
}

#[test]
fn formats_page_and_scenario_readme_state_the_size_limits() {
    let r =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/formats.md")).unwrap();
    let s = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/README.md"))
        .unwrap();
    for (what, n) in [
        ("control points per vehicle", limits::MAX_CONTROL_POINTS),
        ("collocation intervals", limits::MAX_COLLOCATION_INTERVALS),
        ("vehicles", limits::MAX_VEHICLES),
        ("weapon samples", limits::MAX_WEAPON_SAMPLES),
    ] {
        let row = format!("| {what} | {n} |");
        assert!(r.contains(&row), "docs/formats.md lacks `{row}`");
        assert!(s.contains(&row), "scenarios/README.md lacks `{row}`");
    }
    let row = format!(
        "| threats, no-fly zones, radars, targets (each) | {} |",
        limits::MAX_OBSTACLES
    );
    assert!(r.contains(&row) && s.contains(&row), "{row}");
    assert!(s.contains("at least 6 with two or more vehicles"));
}
