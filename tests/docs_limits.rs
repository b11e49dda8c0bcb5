//! The documents agree with the code: the option table of every backend in
//! docs/options.md is exactly the one `ctp_solvers::options` checks (whose
//! default column each backend's unit tests tie to its typed defaults), and the size
//! limits in docs/formats.md and scenarios/README.md are the ones scenario
//! validation enforces.

use ctp_model::scenario::limits;

/// The table rows (`| ...`) of the section `## {name}` of a markdown page.
fn section_table(page: &str, name: &str) -> Option<String> {
    let head = format!("## {name}\n");
    let start = page.find(&head)? + head.len();
    let body = &page[start..];
    let body = &body[..body.find("\n## ").unwrap_or(body.len())];
    Some(
        body.lines()
            .filter(|l| l.starts_with('|'))
            .map(|l| format!("{l}\n"))
            .collect(),
    )
}

#[test]
fn the_options_page_lists_every_backends_options_as_checked() {
    // Both ways: each backend's section of docs/options.md holds exactly
    // the rows of its table in `ctp_solvers::options` (no row missing, none
    // extra or stale), and those tables' defaults are the typed structs'
    // (the unit tests of `sqp::options`, `alm` and `options::ipopt`).
    let r =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/options.md")).unwrap();
    let wrong: Vec<String> = ["sqp", "alm", "ipopt"]
        .iter()
        .map(|b| (b, ctp_solvers::options::markdown(b), section_table(&r, b)))
        .filter(|(_, t, doc)| doc.as_deref() != Some(t.as_str()))
        .map(|(b, t, doc)| format!("{b}: expected\n{t}\nfound\n{}", doc.unwrap_or_default()))
        .collect();
    assert!(
        wrong.is_empty(),
        "docs/options.md's option tables differ from ctp_solvers::options:\n{}",
        wrong.join("\n")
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
