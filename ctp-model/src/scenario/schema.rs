//! The rules of the scenario file schema (`scenarios/README.md`): every
//! value finite, within its documented range, names unique and known,
//! in a fixed order of checks.

use super::{limits, Scenario, ScenarioError, Timing, SAMPLES_ORDER, SUPPORTED_DEGREE};
use std::collections::HashMap;

impl Scenario {
    /// Every rule of the file schema violated, in a fixed order (empty if
    /// none), without compiling the terms: [`Scenario::validation_errors`]
    /// adds those.
    pub fn schema_errors(&self) -> Vec<ScenarioError> {
        let mut v = Validator::default();
        v.run(self);
        v.errors
    }
}

#[derive(Default)]
pub(super) struct Validator {
    pub(super) errors: Vec<ScenarioError>,
}

impl Validator {
    fn push(&mut self, e: ScenarioError) {
        self.errors.push(e);
    }

    pub(super) fn invalid(&mut self, path: impl Into<String>, message: impl Into<String>) {
        self.push(ScenarioError::Invalid {
            path: path.into(),
            message: message.into(),
        });
    }

    /// Returns true if finite.
    fn finite(&mut self, path: &str, value: f64) -> bool {
        if value.is_finite() {
            true
        } else {
            self.push(ScenarioError::NotFinite {
                path: path.to_string(),
                value,
            });
            false
        }
    }

    fn finite_all(&mut self, path: &str, values: &[f64]) -> bool {
        let mut ok = true;
        for (i, &x) in values.iter().enumerate() {
            ok &= self.finite(&format!("{path}[{i}]"), x);
        }
        ok
    }

    fn positive(&mut self, path: &str, value: f64) {
        if self.finite(path, value) && value <= 0.0 {
            self.push(ScenarioError::NotPositive {
                path: path.to_string(),
                value,
            });
        }
    }

    fn non_negative(&mut self, path: &str, value: f64) {
        if self.finite(path, value) && value < 0.0 {
            self.push(ScenarioError::Negative {
                path: path.to_string(),
                value,
            });
        }
    }

    /// `[min, max]` with min <= max (or min < max if `strict`). Returns true
    /// if the pair is usable.
    fn pair(&mut self, path: &str, p: [f64; 2], strict: bool) -> bool {
        if !self.finite_all(path, &p) {
            return false;
        }
        if p[0] > p[1] {
            self.push(ScenarioError::MinAboveMax {
                path: path.to_string(),
                min: p[0],
                max: p[1],
            });
            return false;
        }
        if strict && p[0] == p[1] {
            self.invalid(
                path,
                format!("min {} == max {}: the interval is empty", p[0], p[1]),
            );
            return false;
        }
        true
    }

    /// Coordinates (or lengths) finite and within the documented bound.
    fn coords(&mut self, path: &str, values: &[f64]) -> bool {
        if !self.finite_all(path, values) {
            return false;
        }
        let mut ok = true;
        for (i, &x) in values.iter().enumerate() {
            if x.abs() > limits::MAX_COORDINATE_M {
                let p = if values.len() == 1 {
                    path.to_string()
                } else {
                    format!("{path}[{i}]")
                };
                self.push(ScenarioError::OutOfRange {
                    path: p,
                    value: x,
                    what: "the plausible coordinates and lengths (m)".into(),
                    min: -limits::MAX_COORDINATE_M,
                    max: limits::MAX_COORDINATE_M,
                });
                ok = false;
            }
        }
        ok
    }

    /// A finite value within a documented plausibility range.
    /// Skipped when `path` already has an error (e.g. "must be positive").
    fn within_limit(&mut self, path: &str, value: f64, what: &str, range: [f64; 2]) {
        if self.errors.iter().any(|e| e.field_path() == Some(path)) {
            return;
        }
        self.within(path, value, what, range, true);
    }

    /// A list no longer than its documented bound.
    fn count(&mut self, path: &str, n: usize, max: usize, what: &str) {
        if n > max {
            self.invalid(
                path,
                format!("{n} {what} exceed the limit of {max} (scenarios/README.md, Limits)"),
            );
        }
    }

    fn within(&mut self, path: &str, value: f64, what: &str, range: [f64; 2], ok: bool) {
        if ok && value.is_finite() && (value < range[0] || value > range[1]) {
            self.push(ScenarioError::OutOfRange {
                path: path.to_string(),
                value,
                what: what.to_string(),
                min: range[0],
                max: range[1],
            });
        }
    }

    fn names<'a>(&mut self, list: &str, names: impl Iterator<Item = &'a str>) {
        let mut seen: HashMap<&str, usize> = HashMap::new();
        for (i, n) in names.enumerate() {
            let path = format!("{list}[{i}].name");
            if n.trim().is_empty() {
                self.invalid(path, format!("{n:?} is empty"));
                continue;
            }
            if let Some(&first) = seen.get(n) {
                self.push(ScenarioError::DuplicateName {
                    path,
                    name: n.to_string(),
                    first: format!("{list}[{first}].name"),
                });
            } else {
                seen.insert(n, i);
            }
        }
    }

    /// Every rule, in the order the errors are reported: the scalars and
    /// `[min, max]` pairs first (later checks compare against the usable
    /// ones), then each list, then the cross-checks of an otherwise valid
    /// scenario.
    fn run(&mut self, s: &Scenario) {
        let ok = self.ranges(s);
        self.weights_and_sizes(s, &ok);
        self.obstacles(s);
        self.weapon(s, &ok);
        self.targets(s);
        self.discretization(s);
        self.vehicles(s, &ok);
        self.timing(s);
        // Geometry and timing that only make sense on an otherwise valid
        // scenario (they use the AAR centres and Gamma).
        if self.errors.is_empty() {
            self.consistency(s);
        }
        self.paper(s);
    }

    /// The name, gravity, the area and the limits; which of their pairs
    /// later checks may compare against.
    fn ranges(&mut self, s: &Scenario) -> Usable {
        if s.name.trim().is_empty() {
            self.invalid("name", format!("{:?} is empty", s.name));
        }
        self.positive("gravity", s.gravity);
        self.within_limit(
            "gravity",
            s.gravity,
            "the plausible gravity (m/s^2)",
            limits::GRAVITY,
        );
        let area_x = self.pair("area.x", s.area.x, true) && self.coords("area.x", &s.area.x);
        let area_y = self.pair("area.y", s.area.y, true) && self.coords("area.y", &s.area.y);
        let l = &s.limits;
        let lh = self.pair("limits.h", l.h, false) && self.coords("limits.h", &l.h);
        let lv = self.pair("limits.v", l.v, false);
        if lv {
            self.within_limit(
                "limits.v[1]",
                l.v[1],
                "the plausible speeds (m/s)",
                [0.0, limits::MAX_SPEED],
            );
        }
        if lv && l.v[0] <= 0.0 {
            self.push(ScenarioError::NotPositive {
                path: "limits.v[0]".into(),
                value: l.v[0],
            });
        } else if lv {
            self.within_limit(
                "limits.v[0]",
                l.v[0],
                "the plausible speeds (m/s)",
                [limits::MIN_SPEED, limits::MAX_SPEED],
            );
        }
        let lg = self.pair("limits.gamma_deg", l.gamma_deg, false);
        if lg {
            for (i, &x) in l.gamma_deg.iter().enumerate() {
                self.within(
                    &format!("limits.gamma_deg[{i}]"),
                    x,
                    "the flight-path angle range",
                    [-90.0, 90.0],
                    true,
                );
            }
        }
        let lmu = self.pair("limits.mu_deg", l.mu_deg, false);
        if lmu {
            for (i, &x) in l.mu_deg.iter().enumerate() {
                if x.abs() >= 90.0 {
                    self.invalid(
                        format!("limits.mu_deg[{i}]"),
                        format!("{x} must lie strictly between -90 and 90 (the smooth bank-limit form needs |mu| < 90 deg)"),
                    );
                }
            }
        }
        let lnx = self.pair("limits.n_x", l.n_x, false);
        let lnh = self.pair("limits.n_h", l.n_h, false);
        for (k, pair, ok) in [("n_x", l.n_x, lnx), ("n_h", l.n_h, lnh)] {
            if ok {
                for (i, &x) in pair.iter().enumerate() {
                    self.within_limit(
                        &format!("limits.{k}[{i}]"),
                        x,
                        "the plausible load factors (g)",
                        [-limits::MAX_LOAD_FACTOR, limits::MAX_LOAD_FACTOR],
                    );
                }
            }
        }
        Usable {
            area_x,
            area_y,
            h: lh,
            v: lv,
            gamma: lg,
            mu: lmu,
            n_x: lnx,
            n_h: lnh,
        }
    }

    /// The objective weights, the safety radius and the list sizes.
    fn weights_and_sizes(&mut self, s: &Scenario, ok: &Usable) {
        for (k, w) in [
            ("time", s.weights.time),
            ("radar", s.weights.radar),
            ("damage", s.weights.damage),
        ] {
            let path = format!("weights.{k}");
            self.non_negative(&path, w);
            self.within_limit(&path, w, "the allowed weights", [0.0, limits::MAX_WEIGHT]);
        }
        self.positive("safety_radius", s.safety_radius);
        if ok.area_x && ok.area_y && s.safety_radius.is_finite() {
            let diag = (s.area.x[1] - s.area.x[0]).hypot(s.area.y[1] - s.area.y[0]);
            if s.safety_radius >= diag {
                self.invalid(
                    "safety_radius",
                    format!(
                        "{} m is not smaller than the diagonal of the area ({diag:.0} m): no two vehicles could ever be that far apart",
                        s.safety_radius
                    ),
                );
            }
        }
        for (list, n) in [
            ("threats", s.threats.len()),
            ("no_fly_zones", s.no_fly_zones.len()),
            ("radars", s.radars.len()),
            ("targets", s.targets.len()),
        ] {
            self.count(list, n, limits::MAX_OBSTACLES, "entries");
        }
        self.count(
            "vehicles",
            s.vehicles.len(),
            limits::MAX_VEHICLES,
            "vehicles",
        );
        self.count(
            "weapon.samples",
            s.weapon.samples.len(),
            limits::MAX_WEAPON_SAMPLES,
            "samples",
        );
    }

    /// Threats, no-fly zones and radars.
    fn obstacles(&mut self, s: &Scenario) {
        self.names("threats", s.threats.iter().map(|t| t.name.as_str()));
        for (i, t) in s.threats.iter().enumerate() {
            self.coords(&format!("threats[{i}].center"), &t.center);
            self.positive(&format!("threats[{i}].radius"), t.radius);
            self.coords(&format!("threats[{i}].radius"), &[t.radius]);
        }
        self.names(
            "no_fly_zones",
            s.no_fly_zones.iter().map(|z| z.name.as_str()),
        );
        for (i, z) in s.no_fly_zones.iter().enumerate() {
            self.coords(&format!("no_fly_zones[{i}].center"), &z.center);
            self.positive(&format!("no_fly_zones[{i}].radius"), z.radius);
            self.coords(&format!("no_fly_zones[{i}].radius"), &[z.radius]);
        }
        self.names("radars", s.radars.iter().map(|r| r.name.as_str()));
        for (i, r) in s.radars.iter().enumerate() {
            self.coords(&format!("radars[{i}].position"), &r.position);
            self.positive(&format!("radars[{i}].c1"), r.c1);
            self.within_limit(
                &format!("radars[{i}].c1"),
                r.c1,
                "the allowed radar exponents",
                [0.0, limits::MAX_RADAR_EXPONENT],
            );
            self.positive(&format!("radars[{i}].c2"), r.c2);
            self.positive(&format!("radars[{i}].rcs"), r.rcs);
        }
    }

    /// The weapon: release state within the limits, spreads, samples.
    fn weapon(&mut self, s: &Scenario, ok: &Usable) {
        let l = &s.limits;
        let w = &s.weapon;
        self.positive("weapon.release_speed", w.release_speed);
        self.within(
            "weapon.release_speed",
            w.release_speed,
            "limits.v",
            l.v,
            ok.v,
        );
        if self.finite("weapon.release_gamma_deg", w.release_gamma_deg) {
            self.within(
                "weapon.release_gamma_deg",
                w.release_gamma_deg,
                "limits.gamma_deg",
                l.gamma_deg,
                ok.gamma,
            );
        }
        if self.finite("weapon.release_altitude", w.release_altitude) {
            self.within(
                "weapon.release_altitude",
                w.release_altitude,
                "limits.h",
                l.h,
                ok.h,
            );
        }
        for (i, &x) in w.aar_half_widths.iter().enumerate() {
            self.non_negative(&format!("weapon.aar_half_widths[{i}]"), x);
        }
        let tt = &w.terminal_tolerance;
        self.non_negative("weapon.terminal_tolerance.speed", tt.speed);
        self.non_negative("weapon.terminal_tolerance.gamma_deg", tt.gamma_deg);
        self.non_negative("weapon.terminal_tolerance.heading_deg", tt.heading_deg);
        self.positive("weapon.lethal_radius", w.lethal_radius);
        let rs = &w.release_sigma;
        for (k, x) in [
            ("x", rs.x),
            ("y", rs.y),
            ("h", rs.h),
            ("v", rs.v),
            ("gamma_deg", rs.gamma_deg),
            ("psi_deg", rs.psi_deg),
        ] {
            self.non_negative(&format!("weapon.release_sigma.{k}"), x);
        }
        if w.samples_order.iter().map(String::as_str).ne(SAMPLES_ORDER) {
            self.invalid(
                "weapon.samples_order",
                format!("{:?} must be exactly {:?}", w.samples_order, SAMPLES_ORDER),
            );
        }
        if w.samples.is_empty() {
            self.invalid("weapon.samples", "no samples (J_dest needs at least one)");
        }
        for (i, row) in w.samples.iter().enumerate() {
            if row.len() != 6 {
                self.invalid(
                    format!("weapon.samples[{i}]"),
                    format!(
                        "has {} entries, expected 6 (x, y, h, v, gamma, psi)",
                        row.len()
                    ),
                );
            }
            if self.finite_all(&format!("weapon.samples[{i}]"), row) {
                if let Some((k, &x)) = row
                    .iter()
                    .enumerate()
                    .find(|(_, x)| x.abs() > limits::MAX_SAMPLE)
                {
                    self.push(ScenarioError::OutOfRange {
                        path: format!("weapon.samples[{i}][{k}]"),
                        value: x,
                        what: "the plausible standard-normal samples".into(),
                        min: -limits::MAX_SAMPLE,
                        max: limits::MAX_SAMPLE,
                    });
                }
            }
        }
        for (k, x) in [
            ("lethal_radius", w.lethal_radius),
            ("release_altitude", w.release_altitude),
            ("release_sigma.x", w.release_sigma.x),
            ("release_sigma.y", w.release_sigma.y),
            ("release_sigma.h", w.release_sigma.h),
        ] {
            self.coords(&format!("weapon.{k}"), &[x]);
        }
        self.coords("weapon.aar_half_widths", &w.aar_half_widths);
    }

    /// Target names and heights.
    fn targets(&mut self, s: &Scenario) {
        let w = &s.weapon;
        self.names("targets", s.targets.iter().map(|t| t.name.as_str()));
        for (i, t) in s.targets.iter().enumerate() {
            let path = format!("targets[{i}].position");
            if self.coords(&path, &t.position) && t.position[2] < limits::MIN_TARGET_HEIGHT_M {
                self.invalid(
                    format!("{path}[2]"),
                    format!(
                        "target height {} m is more than {} km below sea level (the deepest point on Earth is about 11 km down)",
                        t.position[2],
                        -limits::MIN_TARGET_HEIGHT_M / 1000.0
                    ),
                );
            }
            if self.finite_all(&path, &t.position)
                && w.release_altitude.is_finite()
                && w.release_altitude <= t.position[2]
            {
                self.invalid(
                    format!("{path}[2]"),
                    format!(
                        "target height {} is not below weapon.release_altitude {} (the fall time needs h_r > h_T)",
                        t.position[2], w.release_altitude
                    ),
                );
            }
        }
    }

    /// Degree, control points, intervals and the multiresolution ladder.
    fn discretization(&mut self, s: &Scenario) {
        let d = &s.discretization;
        if d.degree != SUPPORTED_DEGREE {
            self.invalid(
                "discretization.degree",
                format!(
                    "{} is not supported: only cubic B-splines (degree 3) are implemented",
                    d.degree
                ),
            );
        }
        if d.control_points < d.degree + 1 {
            self.invalid(
                "discretization.control_points",
                format!(
                    "{} is fewer than degree + 1 = {} needed by a degree-{} B-spline",
                    d.control_points,
                    d.degree + 1,
                    d.degree
                ),
            );
        }
        if d.control_points > d.degree {
            if let Err(e) = s.check_discretization(d.control_points, d.collocation_intervals) {
                self.push(e);
            }
        }
        if d.collocation_intervals < 1 {
            self.invalid(
                "discretization.collocation_intervals",
                format!("{} must be at least 1", d.collocation_intervals),
            );
        }
        if d.multiresolution.is_empty() {
            self.invalid(
                "discretization.multiresolution",
                "is empty (give at least [collocation_intervals])",
            );
        }
        for (i, &n) in d.multiresolution.iter().enumerate() {
            let path = format!("discretization.multiresolution[{i}]");
            if n == 0 {
                self.invalid(path, "0 intervals (each entry must be at least 1)");
            } else if i > 0 && n <= d.multiresolution[i - 1] {
                self.invalid(
                    path,
                    format!(
                        "{n} is not greater than the previous entry {} (entries must increase strictly)",
                        d.multiresolution[i - 1]
                    ),
                );
            }
        }
        if let Some(&last) = d.multiresolution.last() {
            if last != d.collocation_intervals {
                self.invalid(
                    format!(
                        "discretization.multiresolution[{}]",
                        d.multiresolution.len() - 1
                    ),
                    format!(
                        "last entry {last} must equal discretization.collocation_intervals {}",
                        d.collocation_intervals
                    ),
                );
            }
        }
    }

    /// Each vehicle's initial state within the limits and outside the
    /// obstacles, and its target known.
    fn vehicles(&mut self, s: &Scenario, ok: &Usable) {
        let l = &s.limits;
        if s.vehicles.is_empty() {
            self.invalid("vehicles", "no vehicles");
        }
        self.names("vehicles", s.vehicles.iter().map(|v| v.name.as_str()));
        let target_names: Vec<&str> = s.targets.iter().map(|t| t.name.as_str()).collect();
        for (j, v) in s.vehicles.iter().enumerate() {
            let p = format!("vehicles[{j}]");
            let pos_path = format!("{p}.initial_position");
            let pos_ok = self.coords(&pos_path, &v.initial_position);
            if pos_ok {
                let ip = v.initial_position;
                self.within(
                    &format!("{pos_path}[0]"),
                    ip[0],
                    "area.x",
                    s.area.x,
                    ok.area_x,
                );
                self.within(
                    &format!("{pos_path}[1]"),
                    ip[1],
                    "area.y",
                    s.area.y,
                    ok.area_y,
                );
                self.within(&format!("{pos_path}[2]"), ip[2], "limits.h", l.h, ok.h);
                for t in &s.threats {
                    let dist = ((ip[0] - t.center[0]).powi(2)
                        + (ip[1] - t.center[1]).powi(2)
                        + (ip[2] - t.center[2]).powi(2))
                    .sqrt();
                    if dist < t.radius {
                        self.invalid(
                            pos_path.clone(),
                            format!(
                                "{:?} is inside threat {:?} (distance {dist} < radius {})",
                                ip, t.name, t.radius
                            ),
                        );
                    }
                }
                for z in &s.no_fly_zones {
                    let dist =
                        ((ip[0] - z.center[0]).powi(2) + (ip[1] - z.center[1]).powi(2)).sqrt();
                    if dist < z.radius {
                        self.invalid(
                            pos_path.clone(),
                            format!(
                                "{:?} is inside no-fly zone {:?} (horizontal distance {dist} < radius {})",
                                ip, z.name, z.radius
                            ),
                        );
                    }
                }
            }
            let sp = format!("{p}.initial_speed");
            self.positive(&sp, v.initial_speed);
            self.within(&sp, v.initial_speed, "limits.v", l.v, ok.v);
            let gp = format!("{p}.initial_gamma_deg");
            if self.finite(&gp, v.initial_gamma_deg) {
                self.within(
                    &gp,
                    v.initial_gamma_deg,
                    "limits.gamma_deg",
                    l.gamma_deg,
                    ok.gamma,
                );
            }
            self.finite(&format!("{p}.initial_heading_deg"), v.initial_heading_deg);
            let c = &v.initial_controls;
            let mp = format!("{p}.initial_controls.mu_deg");
            if self.finite(&mp, c.mu_deg) {
                self.within(&mp, c.mu_deg, "limits.mu_deg", l.mu_deg, ok.mu);
            }
            let xp = format!("{p}.initial_controls.n_x");
            if self.finite(&xp, c.n_x) {
                self.within(&xp, c.n_x, "limits.n_x", l.n_x, ok.n_x);
            }
            let hp = format!("{p}.initial_controls.n_h");
            if self.finite(&hp, c.n_h) {
                self.within(&hp, c.n_h, "limits.n_h", l.n_h, ok.n_h);
            }
            if !target_names.contains(&v.target.as_str()) {
                self.push(ScenarioError::UnknownName {
                    path: format!("{p}.target"),
                    value: v.target.clone(),
                    kind: "target",
                    known: target_names.join(", "),
                });
            }
            self.finite(&format!("{p}.attack_heading_deg"), v.attack_heading_deg);
        }
    }

    /// A `sequence` order naming every vehicle exactly once.
    fn timing(&mut self, s: &Scenario) {
        if let Timing::Sequence {
            order, interval_s, ..
        } = &s.timing
        {
            self.non_negative("timing.interval_s", *interval_s);
            let vehicle_names: Vec<&str> = s.vehicles.iter().map(|v| v.name.as_str()).collect();
            let mut seen: HashMap<&str, usize> = HashMap::new();
            for (i, n) in order.iter().enumerate() {
                let path = format!("timing.order[{i}]");
                if !vehicle_names.contains(&n.as_str()) {
                    self.push(ScenarioError::UnknownName {
                        path,
                        value: n.clone(),
                        kind: "vehicle",
                        known: vehicle_names.join(", "),
                    });
                } else if let Some(&first) = seen.get(n.as_str()) {
                    self.push(ScenarioError::DuplicateName {
                        path,
                        name: n.clone(),
                        first: format!("timing.order[{first}]"),
                    });
                } else {
                    seen.insert(n, i);
                }
            }
            let missing: Vec<&str> = vehicle_names
                .iter()
                .copied()
                .filter(|n| !order.iter().any(|o| o == n))
                .collect();
            if !missing.is_empty() {
                self.invalid(
                    "timing.order",
                    format!(
                        "{:?} does not name every vehicle exactly once (missing: {})",
                        order,
                        missing.join(", ")
                    ),
                );
            }
        }
    }

    /// Paper figures (optional, informative): numbers must be finite.
    fn paper(&mut self, s: &Scenario) {
        if let Some(paper) = &s.paper {
            for (k, list) in [
                ("gamma_s", &paper.gamma_s),
                ("mean_detection", &paper.mean_detection),
                ("damage", &paper.damage),
            ] {
                if let Some(list) = list {
                    self.finite_all(&format!("paper.{k}"), list);
                }
            }
        }
    }
}

/// Which `[min, max]` pairs passed their own checks and may bound later
/// values (a value is not compared against a broken range).
#[derive(Clone, Copy)]
struct Usable {
    area_x: bool,
    area_y: bool,
    h: bool,
    v: bool,
    gamma: bool,
    mu: bool,
    n_x: bool,
    n_h: bool,
}
