//! Scenario and solution file tests: schema, validation rules, MODEL.md figures.
//!
//! Longer than 800 lines: one short test per schema rule and file case, in one test binary (each binary costs CI a link).

use ctp_model::scenario::{deg2rad, Scenario, ScenarioError, Threat, Timing};
use ctp_model::solution::{SolutionError, SolutionFile, VehicleSolution};
use serde_json::{json, Value};

type JsonEdit = Box<dyn Fn(&mut Value)>;
type ScenarioEdit = fn(&mut Scenario);
type SolutionEdit = fn(&mut SolutionFile);

const BUNDLED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/");
const SHARED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/scenarios/");

fn bundled_path(name: &str) -> String {
    format!("{BUNDLED}{name}.json")
}

fn load(name: &str) -> Scenario {
    Scenario::load(bundled_path(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn raw(name: &str) -> Value {
    let text = std::fs::read_to_string(bundled_path(name)).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Parse a modified JSON value, expecting an error; returns its message.
fn json_err(v: &Value) -> ScenarioError {
    match Scenario::from_json_str(&v.to_string()) {
        Ok(_) => panic!("expected an error for the modified scenario"),
        Err(e) => e,
    }
}

/// Validate a modified struct, expecting an error.
fn val_err(s: &Scenario) -> String {
    match s.validate() {
        Ok(()) => panic!("expected a validation error"),
        Err(e) => e.to_string(),
    }
}

fn assert_contains(msg: &str, needle: &str) {
    assert!(
        msg.contains(needle),
        "message {msg:?} does not contain {needle:?}"
    );
}

// ---------------------------------------------------------------- loading

#[test]
fn bundled_scenarios_load_and_validate() {
    let s1 = load("scenario1");
    assert_eq!(s1.name, "scenario1");
    assert_eq!(s1.vehicles.len(), 2);
    assert_eq!(s1.targets.len(), 2);
    assert_eq!(s1.threats.len(), 3);
    assert_eq!(s1.no_fly_zones.len(), 3);
    assert_eq!(s1.radars.len(), 3);
    assert_eq!(s1.weapon.samples.len(), 32);
    assert_eq!(s1.timing, Timing::Simultaneous);
    assert_eq!(s1.limits.v, [60.0, 300.0]);
    assert_eq!(s1.discretization.multiresolution, vec![25, 50, 100]);
    let paper = s1.paper.as_ref().unwrap();
    assert_eq!(paper.gamma_s.as_deref(), Some(&[465.0, 530.0][..]));
    assert!(s1.validation_errors().is_empty());

    let s2 = load("scenario2");
    assert_eq!(s2.vehicles.len(), 3);
    assert_eq!(
        s2.timing,
        Timing::Sequence {
            order: vec!["UCAV1".into(), "UCAV2".into(), "UCAV3".into()],
            interval_s: 30.0,
            tight: true
        }
    );
    assert_eq!(s2.arrival_order(), vec![0, 1, 2]);
    assert_eq!(s2.vehicles[1].target, "T1");
}

#[test]
fn round_trip_is_identity() {
    for name in ["scenario1", "scenario2"] {
        let s = load(name);
        let text = s.to_json_string().unwrap();
        let back = Scenario::from_json_str(&text).unwrap();
        assert_eq!(s, back, "{name}");
        // Same JSON value as the file, up to integer/float spelling of numbers.
        let a: Value = serde_json::from_str(&text).unwrap();
        let again: Scenario = serde_json::from_value(a).unwrap();
        assert_eq!(again, s);
    }
}

#[test]
fn bundled_files_equal_shared_files() {
    if !std::path::Path::new(SHARED).is_dir() {
        eprintln!("note: {SHARED} is absent; skipping the bundled-vs-shared comparison");
        return;
    }
    for name in ["scenario1", "scenario2"] {
        let shared_text = std::fs::read_to_string(format!("{SHARED}{name}.json")).unwrap();
        let shared: Value = serde_json::from_str(&shared_text).unwrap();
        assert_eq!(
            raw(name),
            shared,
            "{name}.json differs from shared/scenarios"
        );
        let parsed = Scenario::from_json_str(&shared_text).unwrap();
        assert_eq!(parsed, load(name));
    }
}

#[test]
fn missing_file_names_the_path() {
    let e = Scenario::load("/nonexistent/dir/nope.json").unwrap_err();
    assert!(matches!(e, ScenarioError::Io { .. }));
    assert_contains(&e.to_string(), "/nonexistent/dir/nope.json");
}

#[test]
fn syntax_error_has_line_and_column() {
    let e = Scenario::from_json_str("{\n  \"name\": \"x\",\n  oops\n}").unwrap_err();
    match &e {
        ScenarioError::Json { line, column, .. } => {
            assert_eq!(*line, 3);
            assert_eq!(*column, 3);
        }
        other => panic!("unexpected {other:?}"),
    }
    assert_contains(&e.to_string(), "line 3, column 3");
}

#[test]
fn load_error_names_file_with_position() {
    let dir = std::env::temp_dir().join(format!("ctp-scenario-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("broken.json");
    std::fs::write(&path, "{\"name\": }").unwrap();
    let e = Scenario::load(&path).unwrap_err();
    let msg = e.to_string();
    assert_contains(&msg, &path.display().to_string());
    assert_contains(&msg, "line 1");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn unknown_keys_are_errors_everywhere() {
    let cases: Vec<(&str, JsonEdit)> = vec![
        ("top", Box::new(|v| v["extra_key"] = json!(1))),
        (
            "limits",
            Box::new(|v| v["limits"]["psi_deg"] = json!([0, 1])),
        ),
        ("area", Box::new(|v| v["area"]["z"] = json!([0, 1]))),
        ("threat", Box::new(|v| v["threats"][0]["height"] = json!(3))),
        ("weapon", Box::new(|v| v["weapon"]["drag"] = json!(0.1))),
        (
            "sigma",
            Box::new(|v| v["weapon"]["release_sigma"]["mu_deg"] = json!(0.1)),
        ),
        (
            "vehicle",
            Box::new(|v| v["vehicles"][1]["mass"] = json!(9000)),
        ),
        (
            "controls",
            Box::new(|v| v["vehicles"][0]["initial_controls"]["thrust"] = json!(1)),
        ),
        (
            "timing",
            Box::new(|v| v["timing"]["interval_s"] = json!(30)),
        ),
        (
            "discretization",
            Box::new(|v| v["discretization"]["order"] = json!(4)),
        ),
    ];
    for (what, f) in cases {
        let mut v = raw("scenario1");
        f(&mut v);
        let msg = json_err(&v).to_string();
        assert_contains(&msg, "unknown field");
        eprintln!("{what}: {msg}");
    }
}

#[test]
fn timing_shape_is_checked() {
    let mut v = raw("scenario1");
    v["timing"] = json!({"kind": "staggered"});
    assert_contains(
        &json_err(&v).to_string(),
        "timing.kind: \"staggered\" is not a timing kind (known: simultaneous, sequence)",
    );
    let mut v = raw("scenario1");
    v["timing"] = json!({"kind": "sequence", "order": ["UCAV1", "UCAV2"], "tight": false});
    assert_contains(
        &json_err(&v).to_string(),
        "timing: missing field `interval_s`",
    );
    let mut v = raw("scenario2");
    v["timing"]["spacing"] = json!(3);
    assert_contains(&json_err(&v).to_string(), "unknown field `spacing`");
    let mut v = raw("scenario2");
    v["timing"].as_object_mut().unwrap().remove("kind");
    assert_contains(&json_err(&v).to_string(), "missing field `kind`");
    // a loose sequence parses and round-trips
    let mut v = raw("scenario2");
    v["timing"]["tight"] = json!(false);
    let s = Scenario::from_json_str(&v.to_string()).unwrap();
    assert!(matches!(s.timing, Timing::Sequence { tight: false, .. }));
    let back: Value = serde_json::from_str(&s.to_json_string().unwrap()).unwrap();
    assert_eq!(back["timing"], v["timing"]);
}

#[test]
fn missing_keys_are_errors() {
    for key in [
        "gravity",
        "units",
        "weapon",
        "timing",
        "vehicles",
        "safety_radius",
    ] {
        let mut v = raw("scenario1");
        v.as_object_mut().unwrap().remove(key);
        assert_contains(&json_err(&v).to_string(), &format!("missing field `{key}`"));
    }
    let mut v = raw("scenario1");
    v["vehicles"][0].as_object_mut().unwrap().remove("target");
    assert_contains(&json_err(&v).to_string(), "missing field `target`");
    let mut v = raw("scenario2");
    v["timing"].as_object_mut().unwrap().remove("tight");
    assert_contains(&json_err(&v).to_string(), "missing field `tight`");
    let mut v = raw("scenario1");
    v["weapon"]["terminal_tolerance"]
        .as_object_mut()
        .unwrap()
        .remove("heading_deg");
    assert_contains(&json_err(&v).to_string(), "missing field `heading_deg`");
}

#[test]
fn description_and_paper_are_optional() {
    let mut v = raw("scenario1");
    v.as_object_mut().unwrap().remove("description");
    v.as_object_mut().unwrap().remove("paper");
    let s = Scenario::from_json_str(&v.to_string()).unwrap();
    assert!(s.description.is_none() && s.paper.is_none());
    // round trip leaves them out
    let back: Value = serde_json::from_str(&s.to_json_string().unwrap()).unwrap();
    assert!(back.get("paper").is_none() && back.get("description").is_none());
}

#[test]
fn paper_is_free_form() {
    let mut v = raw("scenario1");
    v["paper"]["table_3"] = json!({"J": 0.51});
    let s = Scenario::from_json_str(&v.to_string()).unwrap();
    let paper = s.paper.as_ref().unwrap();
    assert_eq!(paper.extra["table_3"], json!({"J": 0.51}));
    let back = Scenario::from_json_str(&s.to_json_string().unwrap()).unwrap();
    assert_eq!(back, s);
}

#[test]
fn wrong_array_lengths_are_errors() {
    let mut v = raw("scenario1");
    v["threats"][0]["center"] = json!([1.0, 2.0]);
    assert!(matches!(json_err(&v), ScenarioError::Json { .. }));
    let mut v = raw("scenario1");
    v["limits"]["h"] = json!([200.0, 8000.0, 9000.0]);
    assert!(matches!(json_err(&v), ScenarioError::Json { .. }));
}

// ---------------------------------------------------------- finiteness

#[test]
fn json_overflowing_number_is_rejected() {
    // serde_json refuses 1e999 ("number out of range") rather than reading inf.
    let mut text = std::fs::read_to_string(bundled_path("scenario1")).unwrap();
    text = text.replacen("\"gravity\": 9.81", "\"gravity\": 1e999", 1);
    let e = Scenario::from_json_str(&text).unwrap_err();
    assert!(matches!(e, ScenarioError::Json { .. }), "{e}");
    assert_contains(&e.to_string(), "out of range");
}

#[test]
fn nan_in_code_is_caught() {
    let mut s = load("scenario1");
    s.threats[0].radius = f64::NAN;
    assert_eq!(val_err(&s), "threats[0].radius: NaN is not finite");

    let mut s = load("scenario1");
    s.vehicles[1].initial_position[0] = f64::INFINITY;
    assert_eq!(
        val_err(&s),
        "vehicles[1].initial_position[0]: inf is not finite"
    );

    let mut s = load("scenario1");
    s.weapon.samples[7][4] = f64::NAN;
    assert_eq!(val_err(&s), "weapon.samples[7][4]: NaN is not finite");

    let mut s = load("scenario1");
    s.limits.n_h[1] = f64::NEG_INFINITY;
    assert_eq!(val_err(&s), "limits.n_h[1]: -inf is not finite");

    let mut s = load("scenario1");
    s.radars[2].c2 = f64::NAN;
    assert_eq!(val_err(&s), "radars[2].c2: NaN is not finite");

    let mut s = load("scenario1");
    s.weights.radar = f64::NAN;
    assert_eq!(val_err(&s), "weights.radar: NaN is not finite");

    let mut s = load("scenario2");
    if let Timing::Sequence { interval_s, .. } = &mut s.timing {
        *interval_s = f64::NAN;
    }
    assert_eq!(val_err(&s), "timing.interval_s: NaN is not finite");

    let mut s = load("scenario1");
    s.paper.as_mut().unwrap().damage.as_mut().unwrap()[0] = f64::NAN;
    assert_eq!(val_err(&s), "paper.damage[0]: NaN is not finite");

    // Serialising a non-finite scenario is refused instead of writing null.
    let mut s = load("scenario1");
    s.gravity = f64::NAN;
    assert!(matches!(
        s.to_json_string(),
        Err(ScenarioError::Serialize(_))
    ));
}

// ---------------------------------------------------------- ranges

#[test]
fn min_above_max_is_an_error() {
    let mut s = load("scenario1");
    s.limits.v = [300.0, 60.0];
    assert_eq!(val_err(&s), "limits.v: min 300 > max 60");

    for (path, set) in [
        (
            "area.x",
            (|s: &mut Scenario| s.area.x = [5.0, 1.0]) as ScenarioEdit,
        ),
        ("area.y", |s| s.area.y = [40000.0, 0.0]),
        ("limits.h", |s| s.limits.h = [9000.0, 200.0]),
        ("limits.gamma_deg", |s| s.limits.gamma_deg = [10.0, -10.0]),
        ("limits.mu_deg", |s| s.limits.mu_deg = [10.0, -10.0]),
        ("limits.n_x", |s| s.limits.n_x = [1.0, -1.0]),
        ("limits.n_h", |s| s.limits.n_h = [8.0, -3.2]),
    ] {
        let mut s = load("scenario1");
        set(&mut s);
        let msg = val_err(&s);
        assert!(msg.starts_with(&format!("{path}: min ")), "{path}: {msg}");
    }

    let mut s = load("scenario1");
    s.area.x = [1000.0, 1000.0];
    assert_contains(&val_err(&s), "area.x: min 1000 == max 1000");
}

#[test]
fn angle_limits_must_be_sane() {
    let mut s = load("scenario1");
    s.limits.mu_deg = [-90.0, 80.0];
    assert_contains(
        &val_err(&s),
        "limits.mu_deg[0]: -90 must lie strictly between -90 and 90",
    );
    let mut s = load("scenario1");
    s.limits.gamma_deg = [-89.0, 95.0];
    assert_contains(&val_err(&s), "limits.gamma_deg[1]: 95 is outside");
}

#[test]
fn non_positive_quantities_are_errors() {
    let cases: Vec<(&str, ScenarioEdit)> = vec![
        ("gravity: 0 must be positive", |s| s.gravity = 0.0),
        ("safety_radius: -1 must be positive", |s| {
            s.safety_radius = -1.0
        }),
        ("threats[1].radius: 0 must be positive", |s| {
            s.threats[1].radius = 0.0
        }),
        ("no_fly_zones[2].radius: -5 must be positive", |s| {
            s.no_fly_zones[2].radius = -5.0
        }),
        ("radars[0].rcs: 0 must be positive", |s| {
            s.radars[0].rcs = 0.0
        }),
        ("radars[0].c1: 0 must be positive", |s| s.radars[0].c1 = 0.0),
        ("weapon.lethal_radius: 0 must be positive", |s| {
            s.weapon.lethal_radius = 0.0
        }),
        ("weapon.release_speed: -250 must be positive", |s| {
            s.weapon.release_speed = -250.0
        }),
        ("vehicles[0].initial_speed: 0 must be positive", |s| {
            s.vehicles[0].initial_speed = 0.0
        }),
        ("limits.v[0]: 0 must be positive", |s| {
            s.limits.v = [0.0, 300.0]
        }),
        // (found by the fuzz test: Gamma_j = d / v_min was infinite)
        (
            "limits.v[0]: 5e-324 is outside the plausible speeds (m/s) [1, 10000]",
            |s| s.limits.v = [5e-324, 300.0],
        ),
        (
            "weapon.release_sigma.gamma_deg: -0.2 must not be negative",
            |s| s.weapon.release_sigma.gamma_deg = -0.2,
        ),
        ("weapon.release_sigma.x: -10 must not be negative", |s| {
            s.weapon.release_sigma.x = -10.0
        }),
        ("weapon.aar_half_widths[2]: -1 must not be negative", |s| {
            s.weapon.aar_half_widths[2] = -1.0
        }),
        (
            "weapon.terminal_tolerance.speed: -5 must not be negative",
            |s| s.weapon.terminal_tolerance.speed = -5.0,
        ),
    ];
    for (expected, set) in cases {
        let mut s = load("scenario1");
        set(&mut s);
        assert_eq!(val_err(&s), expected);
    }
    // sigma zero is allowed (a deterministic release)
    let mut s = load("scenario1");
    s.weapon.release_sigma.v = 0.0;
    s.validate().unwrap();
}

#[test]
fn negative_weights_are_errors() {
    let mut s = load("scenario1");
    s.weights.damage = -0.3;
    assert_eq!(val_err(&s), "weights.damage: -0.3 must not be negative");
    let mut s = load("scenario1");
    s.weights.time = 0.0;
    s.validate().unwrap();
}

// ---------------------------------------------------------- names

#[test]
fn unknown_target_is_an_error() {
    let mut v = raw("scenario1");
    v["vehicles"][1]["target"] = json!("T9");
    let e = json_err(&v);
    assert!(matches!(e, ScenarioError::UnknownName { .. }));
    assert_eq!(
        e.to_string(),
        "vehicles[1].target: \"T9\" is not a target (known: T1, T2)"
    );
    assert_eq!(e.field_path(), Some("vehicles[1].target"));
}

#[test]
fn duplicate_names_are_errors() {
    let cases: Vec<(&str, ScenarioEdit)> = vec![
        (
            "vehicles[1].name: duplicate name \"UCAV1\" (first at vehicles[0].name)",
            |s| s.vehicles[1].name = "UCAV1".into(),
        ),
        (
            "targets[1].name: duplicate name \"T1\" (first at targets[0].name)",
            |s| s.targets[1].name = "T1".into(),
        ),
        (
            "threats[2].name: duplicate name \"TH1\" (first at threats[0].name)",
            |s| s.threats[2].name = "TH1".into(),
        ),
        (
            "no_fly_zones[1].name: duplicate name \"NF1\" (first at no_fly_zones[0].name)",
            |s| s.no_fly_zones[1].name = "NF1".into(),
        ),
        (
            "radars[2].name: duplicate name \"RD2\" (first at radars[1].name)",
            |s| s.radars[2].name = "RD2".into(),
        ),
    ];
    for (expected, set) in cases {
        let mut s = load("scenario1");
        set(&mut s);
        assert_eq!(val_err(&s), expected);
    }
    let mut s = load("scenario1");
    s.threats[0].name = " ".into();
    assert_contains(&val_err(&s), "threats[0].name: \" \" is empty");
}

#[test]
fn no_vehicles_is_an_error() {
    let mut s = load("scenario1");
    s.vehicles.clear();
    assert_eq!(val_err(&s), "vehicles: no vehicles");
}

// ---------------------------------------------------------- initial state

#[test]
fn initial_point_inside_threat_is_an_error() {
    let mut s = load("scenario1");
    // TH1 centre (7500, 15000, 0), R 3500: 3000 m above the centre is inside.
    s.vehicles[0].initial_position = [7500.0, 15000.0, 3000.0];
    let msg = val_err(&s);
    assert_contains(&msg, "vehicles[0].initial_position");
    assert_contains(&msg, "inside threat \"TH1\"");
    // Directly above at 3600 m is outside the hemisphere (and no NFZ there).
    s.vehicles[0].initial_position = [7500.0, 15000.0, 3600.0];
    s.validate().unwrap();
}

#[test]
fn initial_point_inside_no_fly_zone_is_an_error() {
    let mut s = load("scenario1");
    // NF1 centre (13500, 9000), R 2000: a cylinder, so altitude does not help.
    s.vehicles[1].initial_position = [14000.0, 9500.0, 7900.0];
    let msg = val_err(&s);
    assert_contains(&msg, "vehicles[1].initial_position");
    assert_contains(&msg, "inside no-fly zone \"NF1\"");
}

#[test]
fn initial_point_outside_area_or_altitude_is_an_error() {
    let mut s = load("scenario1");
    s.vehicles[0].initial_position[0] = -10.0;
    assert_eq!(
        val_err(&s),
        "vehicles[0].initial_position[0]: -10 is outside area.x [0, 30000]"
    );
    let mut s = load("scenario1");
    s.vehicles[1].initial_position[1] = 40000.5;
    assert_eq!(
        val_err(&s),
        "vehicles[1].initial_position[1]: 40000.5 is outside area.y [0, 40000]"
    );
    let mut s = load("scenario1");
    s.vehicles[1].initial_position[2] = 100.0;
    assert_eq!(
        val_err(&s),
        "vehicles[1].initial_position[2]: 100 is outside limits.h [200, 8000]"
    );
}

#[test]
fn initial_speed_outside_limits_is_an_error() {
    let mut s = load("scenario1");
    s.vehicles[1].initial_speed = 320.0;
    assert_eq!(
        val_err(&s),
        "vehicles[1].initial_speed: 320 is outside limits.v [60, 300]"
    );
    let mut s = load("scenario1");
    s.vehicles[0].initial_speed = 59.0;
    assert_contains(&val_err(&s), "vehicles[0].initial_speed: 59 is outside");
}

#[test]
fn initial_angles_and_controls_outside_limits_are_errors() {
    let cases: Vec<(&str, ScenarioEdit)> = vec![
        (
            "vehicles[0].initial_gamma_deg: 90 is outside limits.gamma_deg",
            |s| s.vehicles[0].initial_gamma_deg = 90.0,
        ),
        (
            "vehicles[0].initial_controls.mu_deg: 85 is outside limits.mu_deg",
            |s| s.vehicles[0].initial_controls.mu_deg = 85.0,
        ),
        (
            "vehicles[1].initial_controls.n_x: 1 is outside limits.n_x",
            |s| s.vehicles[1].initial_controls.n_x = 1.0,
        ),
        (
            "vehicles[1].initial_controls.n_h: -4 is outside limits.n_h",
            |s| s.vehicles[1].initial_controls.n_h = -4.0,
        ),
    ];
    for (expected, set) in cases {
        let mut s = load("scenario1");
        set(&mut s);
        assert_contains(&val_err(&s), expected);
    }
}

// ---------------------------------------------------------- weapon

#[test]
fn release_altitude_must_be_above_targets() {
    let mut s = load("scenario1");
    s.targets[1].position[2] = 2000.0;
    assert_contains(
        &val_err(&s),
        "targets[1].position[2]: target height 2000 is not below weapon.release_altitude 2000",
    );
    let mut s = load("scenario1");
    s.weapon.release_altitude = 150.0;
    s.limits.h = [0.0, 8000.0];
    s.targets[0].position[2] = 300.0;
    assert_contains(
        &val_err(&s),
        "targets[0].position[2]: target height 300 is not below",
    );
}

#[test]
fn release_state_must_be_within_limits() {
    let mut s = load("scenario1");
    s.weapon.release_speed = 350.0;
    assert_eq!(
        val_err(&s),
        "weapon.release_speed: 350 is outside limits.v [60, 300]"
    );
    let mut s = load("scenario1");
    s.weapon.release_altitude = 9000.0;
    assert_eq!(
        val_err(&s),
        "weapon.release_altitude: 9000 is outside limits.h [200, 8000]"
    );
}

#[test]
fn samples_shape_and_order_are_checked() {
    let mut s = load("scenario1");
    s.weapon.samples[3].pop();
    assert_eq!(
        val_err(&s),
        "weapon.samples[3]: has 5 entries, expected 6 (x, y, h, v, gamma, psi)"
    );
    let mut s = load("scenario1");
    s.weapon.samples[0].push(0.5);
    assert_contains(&val_err(&s), "weapon.samples[0]: has 7 entries");
    let mut s = load("scenario1");
    s.weapon.samples.clear();
    assert_contains(&val_err(&s), "weapon.samples: no samples");
    let mut s = load("scenario1");
    s.weapon.samples_order.swap(0, 1);
    assert_contains(&val_err(&s), "weapon.samples_order: [\"y\", \"x\"");
    let mut s = load("scenario1");
    s.weapon.samples_order.pop();
    assert_contains(&val_err(&s), "weapon.samples_order:");
    // via JSON too
    let mut v = raw("scenario1");
    v["weapon"]["samples"][5] = json!([0.1, 0.2]);
    assert_contains(
        &json_err(&v).to_string(),
        "weapon.samples[5]: has 2 entries",
    );
}

// ---------------------------------------------------------- discretisation

#[test]
fn discretization_rules() {
    let cases: Vec<(&str, ScenarioEdit)> = vec![
        (
            "discretization.degree: 4 is not supported: only cubic B-splines (degree 3) are implemented",
            |s| s.discretization.degree = 4,
        ),
        (
            "discretization.control_points: 3 is fewer than degree + 1 = 4 needed by a degree-3 B-spline",
            |s| s.discretization.control_points = 3,
        ),
        ("discretization.collocation_intervals: 0 must be at least 1", |s| {
            s.discretization.collocation_intervals = 0;
            s.discretization.multiresolution = vec![0];
        }),
        (
            "discretization.multiresolution[0]: 0 intervals (each entry must be at least 1)",
            |s| s.discretization.multiresolution = vec![0, 50, 100],
        ),
        (
            "discretization.multiresolution[2]: 50 is not greater than the previous entry 50 (entries must increase strictly)",
            |s| s.discretization.multiresolution = vec![25, 50, 50, 100],
        ),
        (
            "discretization.multiresolution[1]: last entry 50 must equal discretization.collocation_intervals 100",
            |s| s.discretization.multiresolution = vec![25, 50],
        ),
        (
            "discretization.multiresolution: is empty (give at least [collocation_intervals])",
            |s| s.discretization.multiresolution.clear(),
        ),
    ];
    for (expected, set) in cases {
        let mut s = load("scenario1");
        set(&mut s);
        assert_eq!(val_err(&s), expected);
    }
    let mut s = load("scenario1");
    s.discretization.multiresolution = vec![100];
    s.discretization.control_points = 6;
    s.validate().unwrap();
    // 4 and 5 control points are a valid cubic B-spline but too few for the
    // collision terms of two or more vehicles; one vehicle may use 4
    for m in [4, 5] {
        let mut s = load("scenario1");
        s.discretization.control_points = m;
        assert_contains(&val_err(&s), "collision terms need at least 6");
        assert_contains(&val_err(&s), "discretization.control_points");
    }
    let mut s = load("scenario1");
    s.discretization.control_points = 4;
    s.vehicles.truncate(1);
    s.validate().unwrap();
}

#[test]
fn uniform_knots_follow_model() {
    let s = load("scenario1");
    let k = s.discretization.uniform_clamped_knots();
    assert_eq!(k.len(), 20 + 3 + 1);
    assert_eq!(&k[..4], &[0.0; 4]);
    assert_eq!(&k[20..], &[1.0; 4]);
    for (i, &x) in k[4..20].iter().enumerate() {
        assert!((x - (i + 1) as f64 / 17.0).abs() < 1e-15);
    }
}

// ---------------------------------------------------------- timing

#[test]
fn sequence_order_rules() {
    let set_order = |s: &mut Scenario, names: &[&str]| {
        if let Timing::Sequence { order, .. } = &mut s.timing {
            *order = names.iter().map(|n| n.to_string()).collect();
        }
    };
    let mut s = load("scenario2");
    set_order(&mut s, &["UCAV1", "UCAV9", "UCAV3"]);
    assert_contains(
        &val_err(&s),
        "timing.order[1]: \"UCAV9\" is not a vehicle (known: UCAV1, UCAV2, UCAV3)",
    );
    let mut s = load("scenario2");
    set_order(&mut s, &["UCAV1", "UCAV3"]);
    assert_contains(
        &val_err(&s),
        "does not name every vehicle exactly once (missing: UCAV2)",
    );
    let mut s = load("scenario2");
    set_order(&mut s, &["UCAV1", "UCAV2", "UCAV3", "UCAV2"]);
    assert_eq!(
        val_err(&s),
        "timing.order[3]: duplicate name \"UCAV2\" (first at timing.order[1])"
    );
    let mut s = load("scenario2");
    set_order(&mut s, &["UCAV3", "UCAV1", "UCAV2"]);
    s.validate().unwrap();
    assert_eq!(s.arrival_order(), vec![2, 0, 1]);
}

#[test]
fn negative_interval_is_an_error() {
    let mut v = raw("scenario2");
    v["timing"]["interval_s"] = json!(-30.0);
    assert_eq!(
        json_err(&v).to_string(),
        "timing.interval_s: -30 must not be negative"
    );
}

#[test]
fn validation_errors_lists_every_problem() {
    let mut s = load("scenario1");
    s.gravity = -1.0;
    s.vehicles[0].target = "T7".into();
    s.weights.time = -1.0;
    let errs = s.validation_errors();
    let paths: Vec<&str> = errs.iter().filter_map(|e| e.field_path()).collect();
    assert_eq!(paths, vec!["gravity", "weights.time", "vehicles[0].target"]);
}

// ---------------------------------------------------------- MODEL.md figures

#[test]
fn deg_helpers() {
    let s = load("scenario1");
    assert!((deg2rad(180.0) - std::f64::consts::PI).abs() < 1e-15);
    assert!((s.vehicles[0].initial_heading_rad() - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    assert!((s.limits.mu_rad()[1] - 80f64.to_radians()).abs() < 1e-15);
    let sig = s.weapon.release_sigma.as_si_array();
    assert_eq!(sig[..4], [10.0, 10.0, 10.0, 1.5]);
    assert!((sig[4] - 0.2f64.to_radians()).abs() < 1e-15);
}

#[test]
fn fall_time_and_range() {
    let s = load("scenario1");
    // level release from 2000 m at 250 m/s: t = sqrt(2 h / g)
    let t = (2.0 * 2000.0 / 9.81f64).sqrt();
    assert!((s.fall_time(0.0) - t).abs() < 1e-12);
    assert!((s.release_range(0.0) - 250.0 * t).abs() < 1e-9);
    // a climbing release flies longer
    let mut s2 = s.clone();
    s2.weapon.release_gamma_deg = 10.0;
    assert!(s2.fall_time(0.0) > t);
}

#[test]
fn scenario1_aar_centres_and_gammas() {
    let s = load("scenario1");
    let c = s.aar_center(0);
    assert!((c[0] - 4640.0).abs() < 0.1, "{c:?}");
    assert!((c[1] - 28971.0).abs() < 0.1, "{c:?}");
    assert_eq!(c[2], 2000.0);
    assert!((s.gamma(0) - 458.31).abs() < 0.01, "{}", s.gamma(0));
    assert!((s.gamma(1) - 551.17).abs() < 0.01, "{}", s.gamma(1));
    let c2 = s.aar_center(1);
    assert!(
        (c2[0] - 14440.0).abs() < 0.1 && (c2[1] - 34971.0).abs() < 0.1,
        "{c2:?}"
    );
}

#[test]
fn scenario2_aar_centres_and_gammas() {
    let s = load("scenario2");
    assert!((s.gamma(0) - 458.31).abs() < 0.01, "{}", s.gamma(0));
    assert!((s.gamma(1) - 498.19).abs() < 0.01, "{}", s.gamma(1));
    assert!((s.gamma(2) - 570.76).abs() < 0.01, "{}", s.gamma(2));
    // UCAV2 attacks T1 heading 135 deg: centre is R_b back along (-1, -1)/sqrt 2.
    let c = s.aar_center(1);
    let rb = s.release_range(0.0);
    let r = rb / 2f64.sqrt();
    assert!((c[0] - (4200.0 + r)).abs() < 1e-9 && (c[1] - (34000.0 - r)).abs() < 1e-9);
    assert!(
        (c[0] - 7769.6).abs() < 0.1 && (c[1] - 30430.4).abs() < 0.1,
        "{c:?}"
    );
}

// ================================================================ solutions

fn sample_solution(s: &Scenario) -> SolutionFile {
    let knots = s.discretization.uniform_clamped_knots();
    let m = s.discretization.control_points;
    let vehicles = s
        .vehicles
        .iter()
        .enumerate()
        .map(|(j, v)| {
            let a = v.initial_position;
            let b = s.aar_center(j);
            let cps = (0..m)
                .map(|i| {
                    let t = i as f64 / (m - 1) as f64;
                    [
                        a[0] + t * (b[0] - a[0]),
                        a[1] + t * (b[1] - a[1]),
                        a[2] + t * (b[2] - a[2]),
                    ]
                })
                .collect();
            VehicleSolution::new(v.name.clone(), 480.0 + j as f64, 3, knots.clone(), cps)
        })
        .collect();
    SolutionFile {
        scenario: s.name.clone(),
        objective: 0.75,
        vehicles,
        extra: Default::default(),
    }
}

fn sol_err(sol: &SolutionFile, s: &Scenario) -> String {
    match sol.validate_against(s) {
        Ok(()) => panic!("expected a solution error"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn solution_round_trip_with_extras() {
    let s = load("scenario2");
    let text = json!({
        "scenario": "scenario2",
        "objective": 1.25,
        "solver": "ipopt",
        "figures": {"min_separation_m": 812.5},
        "vehicles": s.vehicles.iter().map(|v| json!({
            "name": v.name,
            "duration_s": 500.0,
            "degree": 3,
            "knots": [0.0, 0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 1.0],
            "control_points": [[0.0, 0.0, 2000.0], [1.0, 1.0, 2000.0], [2.0, 2.0, 2000.0],
                               [3.0, 3.0, 2000.0], [4.0, 4.0, 2000.0]],
            "j_prd": 0.12
        })).collect::<Vec<_>>()
    })
    .to_string();
    let sol = SolutionFile::from_json_str(&text).unwrap();
    assert_eq!(sol.extra["solver"], json!("ipopt"));
    assert_eq!(sol.vehicles[2].extra["j_prd"], json!(0.12));
    sol.validate_against(&s).unwrap();

    let dir = std::env::temp_dir().join(format!("ctp-solution-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("sol.json");
    sol.save(&path).unwrap();
    let back = SolutionFile::load(&path).unwrap();
    assert_eq!(back, sol);
    let original: Value = serde_json::from_str(&text).unwrap();
    let written: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(original, written);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn solution_load_errors_name_path_and_field() {
    let e = SolutionFile::load("/nonexistent/sol.json").unwrap_err();
    assert!(matches!(e, SolutionError::Read { .. }));
    assert_contains(&e.to_string(), "/nonexistent/sol.json");

    let text = json!({"scenario": "scenario1", "objective": 1.0,
                      "vehicles": [{"name": "UCAV1", "degree": 3, "knots": [], "control_points": []}]})
    .to_string();
    let e = SolutionFile::from_json_str(&text).unwrap_err();
    assert_contains(&e.to_string(), "missing field `duration_s`");

    let e = SolutionFile::from_json_str("{\"scenario\": 3}").unwrap_err();
    assert!(matches!(e, SolutionError::Json { line: 1, .. }), "{e}");

    let e = SolutionFile::load(bundled_path("scenario1")).unwrap_err();
    assert_contains(&e.to_string(), "scenario1.json");

    let s = load("scenario1");
    let mut sol = sample_solution(&s);
    sol.objective = f64::NAN;
    let e = sol
        .save(std::env::temp_dir().join("ctp-never-written.json"))
        .unwrap_err();
    assert!(matches!(e, SolutionError::Serialize(_)));
    let e = sol.save("/nonexistent/dir/out.json");
    assert!(matches!(e, Err(SolutionError::Serialize(_))));
    sol.objective = 1.0;
    let e = sol.save("/nonexistent/dir/out.json").unwrap_err();
    assert!(matches!(e, SolutionError::Write { .. }));
    assert_contains(&e.to_string(), "/nonexistent/dir/out.json");
}

#[test]
fn solution_vehicle_names_must_match() {
    let s = load("scenario2");
    sample_solution(&s).validate_against(&s).unwrap();

    let mut sol = sample_solution(&s);
    sol.vehicles.pop();
    assert_eq!(
        sol_err(&sol, &s),
        "vehicles: missing vehicle(s) of scenario2: UCAV3"
    );

    let mut sol = sample_solution(&s);
    sol.vehicles[1].name = "UCAV7".into();
    assert_contains(
        &sol_err(&sol, &s),
        "vehicles[1].name: \"UCAV7\" is not a vehicle of scenario2",
    );

    let mut sol = sample_solution(&s);
    sol.vehicles[2].name = "UCAV1".into();
    assert_eq!(
        sol_err(&sol, &s),
        "vehicles[2].name: duplicate vehicle \"UCAV1\""
    );

    let mut sol = sample_solution(&s);
    sol.vehicles.swap(0, 2);
    sol.validate_against(&s).unwrap();

    let mut sol = sample_solution(&s);
    sol.scenario = "scenario1".into();
    assert_contains(
        &sol_err(&sol, &s),
        "scenario: \"scenario1\" is not the scenario \"scenario2\"",
    );
}

#[test]
fn solution_spline_rules() {
    let s = load("scenario1");
    let cases: Vec<(&str, SolutionEdit)> = vec![
        ("vehicles[0].degree: 2 is not 3", |f| {
            f.vehicles[0].degree = 2
        }),
        (
            "vehicles[1].knots: has 23 knots, expected control_points + degree + 1",
            |f| {
                f.vehicles[1].knots.pop();
            },
        ),
        (
            "vehicles[0].knots[10]: 0.1 is less than the previous knot",
            |f| f.vehicles[0].knots[10] = 0.1,
        ),
        ("vehicles[0].knots[3]: 0.01 must be 0", |f| {
            f.vehicles[0].knots[3] = 0.01
        }),
        ("vehicles[1].knots[23]: 1.5 must be 1", |f| {
            f.vehicles[1].knots[23] = 1.5
        }),
        (
            "vehicles[0].knots[4]: interior knot 0 must lie strictly inside",
            |f| f.vehicles[0].knots[4] = 0.0,
        ),
        ("vehicles[0].knots[5]: NaN is not finite", |f| {
            f.vehicles[0].knots[5] = f64::NAN
        }),
        ("vehicles[1].control_points[4][2]: NaN is not finite", |f| {
            f.vehicles[1].control_points[4][2] = f64::NAN
        }),
        (
            "vehicles[0].duration_s: 0 must be positive and finite",
            |f| f.vehicles[0].duration_s = 0.0,
        ),
        (
            "vehicles[0].duration_s: inf must be positive and finite",
            |f| f.vehicles[0].duration_s = f64::INFINITY,
        ),
        (
            "vehicles[1].duration_s: -3 must be positive and finite",
            |f| f.vehicles[1].duration_s = -3.0,
        ),
        ("vehicles[0].control_points: 3 control points", |f| {
            f.vehicles[0].control_points.truncate(3);
            f.vehicles[0].knots = vec![0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0];
        }),
        ("objective: NaN is not finite", |f| f.objective = f64::NAN),
    ];
    for (expected, set) in cases {
        let mut sol = sample_solution(&s);
        set(&mut sol);
        assert_contains(&sol_err(&sol, &s), expected);
    }
    // A non-uniform clamped knot vector is fine.
    let mut sol = sample_solution(&s);
    sol.vehicles[0].knots[4] = 0.01;
    sol.validate_against(&s).unwrap();
}

// ------------------------------------------- static consistency and limits

#[test]
fn impossible_missions_are_refused_naming_the_field() {
    let cases: Vec<(&str, &str, ScenarioEdit)> = vec![
        ("gravity", "plausible gravity", |s| s.gravity = 1e-300),
        ("weights.radar", "allowed weights", |s| {
            s.weights.radar = 1e300
        }),
        ("safety_radius", "diagonal of the area", |s| {
            s.safety_radius = 1e7
        }),
        ("targets[0].position[2]", "below sea level", |s| {
            s.targets[0].position[2] = -100_000.0
        }),
        (
            "vehicles[0].attack_heading_deg",
            "lies outside area.x",
            |s| s.targets[0].position[0] = s.area.x[1] + 20_000.0,
        ),
        (
            "vehicles[1].initial_position",
            "closer than safety_radius",
            |s| {
                let p = s.vehicles[0].initial_position;
                s.vehicles[1].initial_position = [p[0] + 100.0, p[1], p[2]];
            },
        ),
        ("threats[0].center[0]", "plausible coordinates", |s| {
            s.threats[0].center[0] = 1e12
        }),
        ("weapon.samples[3][2]", "standard-normal", |s| {
            s.weapon.samples[3][2] = 1e6
        }),
        ("radars[0].c1", "radar exponents", |s| s.radars[0].c1 = 1e3),
        ("limits.v[1]", "plausible speeds", |s| s.limits.v[1] = 1e9),
        ("limits.n_h[1]", "load factors", |s| s.limits.n_h[1] = 1e9),
        ("weapon.release_speed", "limits.v", |s| {
            s.weapon.release_speed = 1000.0
        }),
        ("weapon.release_gamma_deg", "limits.gamma_deg", |s| {
            s.weapon.release_gamma_deg = 89.5
        }),
        ("timing.kind", "simultaneous arrival is impossible", |s| {
            // UCAV2 starts next to its AAR: 10 Gamma is short, UCAV1 is far
            let c = s.aar_center(1);
            s.vehicles[1].initial_position = [c[0], c[1] - 150.0, c[2]];
        }),
    ];
    for (path, fragment, edit) in cases {
        let mut s = load("scenario1");
        edit(&mut s);
        let e = s.validate().expect_err(path);
        let msg = e.to_string();
        assert_eq!(e.field_path(), Some(path), "{msg}");
        assert_contains(&msg, fragment);
    }
    // sequence: an interval beyond the duration bounds (10 Gamma)
    let mut s = load("scenario2");
    if let Timing::Sequence { interval_s, .. } = &mut s.timing {
        *interval_s = 1e6;
    }
    let msg = val_err(&s);
    assert_contains(&msg, "timing.interval_s: 1000000 s cannot be met");
    assert_contains(&msg, "10 Gamma");
    // a loose sequence with the same interval cannot be met either
    if let Timing::Sequence { tight, .. } = &mut s.timing {
        *tight = false;
    }
    assert_contains(&val_err(&s), "timing.interval_s");
}

#[test]
fn sizes_beyond_the_limits_state_the_memory_they_would_need() {
    let mut s = load("scenario1");
    s.discretization.control_points = 1 << 40;
    let msg = val_err(&s);
    assert_contains(
        &msg,
        "discretization.control_points: 1099511627776 exceeds the limit of 500",
    );
    assert_contains(&msg, "of memory");
    let mut s = load("scenario1");
    s.discretization.collocation_intervals = 1 << 32;
    s.discretization.multiresolution = vec![1 << 32];
    let msg = val_err(&s);
    assert_contains(
        &msg,
        "discretization.collocation_intervals: 4294967296 exceeds the limit of 5000",
    );
    assert_contains(&msg, "81.1 TB of memory");
    let mut s = load("scenario1");
    s.discretization.collocation_intervals = 100_000;
    s.discretization.multiresolution = vec![100_000];
    assert_contains(&val_err(&s), "exceeds the limit of 5000");
    let mut s = load("scenario1");
    let v0 = s.vehicles[0].clone();
    s.vehicles = (0..200)
        .map(|i| {
            let mut v = v0.clone();
            v.name = format!("U{i}");
            v
        })
        .collect();
    assert_contains(
        &val_err(&s),
        "vehicles: 200 vehicles exceed the limit of 64",
    );
    let mut s = load("scenario1");
    let row = s.weapon.samples[0].clone();
    s.weapon.samples = vec![row; 5000];
    assert_contains(
        &val_err(&s),
        "weapon.samples: 5000 samples exceed the limit of 1000",
    );
    let mut s = load("scenario1");
    let t0 = s.threats[0].clone();
    s.threats = (0..300)
        .map(|i| Threat {
            name: format!("X{i}"),
            ..t0.clone()
        })
        .collect();
    assert_contains(&val_err(&s), "threats: 300 entries exceed the limit of 200");
    // within every per-size limit but too big together
    let mut s = load("scenario1");
    s.discretization.control_points = 500;
    s.discretization.collocation_intervals = 5000;
    s.discretization.multiresolution = vec![5000];
    s.validate().unwrap(); // 2 vehicles: about 0.2 GB
    let s = load("scenario1");
    assert_contains(
        &s.check_discretization(20, 6000).unwrap_err().to_string(),
        "collocation_intervals: 6000 exceeds",
    );
    assert_contains(
        &s.check_discretization(5, 100).unwrap_err().to_string(),
        "collision terms need at least 6",
    );
    s.check_discretization(500, 5000).unwrap();
    assert!(
        ctp_model::scenario::estimated_nlp_bytes(64, 500, 5000, 400)
            > ctp_model::scenario::limits::MAX_NLP_BYTES
    );
}

#[test]
fn utf8_byte_order_mark_is_accepted() {
    let text = std::fs::read_to_string(bundled_path("scenario1")).unwrap();
    let with_bom = format!("\u{feff}{text}");
    assert_eq!(
        Scenario::from_json_str(&with_bom).unwrap(),
        load("scenario1")
    );
    let d = std::env::temp_dir().join(format!("ctp-bom-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join("s.json");
    std::fs::write(&p, with_bom.as_bytes()).unwrap();
    assert_eq!(Scenario::load(&p).unwrap(), load("scenario1"));
}

#[test]
fn collision_window_agrees_with_the_terms() {
    assert_eq!(
        ctp_model::scenario::MIN_CONTROL_POINTS_WITH_COLLISIONS,
        ctp_model::declare::SEP_WINDOW
    );
}
