#!/usr/bin/env python3
"""Writes the bad-input catalogue: mutated scenario and solution files and
catalogue.json (for each case: the ctp arguments, the expected exit code and
a fragment of the expected message). Run from the project folder:

    python3 tests/bad_inputs/make_catalogue.py

`base_solution.json` (a scenario-1 solution of `ctp solve --collocation 20`,
samples dropped) and `alm_solution.json` (the same with --solver alm, with
its stage histories) are the unmutated controls; tests/bad_inputs.rs runs
every case through the ctp binary."""

import copy
import json
import os

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
REL = "tests/bad_inputs"


def load(p):
    with open(os.path.join(ROOT, p)) as f:
        return json.load(f)


S1 = load("scenarios/scenario1.json")
S2 = load("scenarios/scenario2.json")
SOL = load(f"{REL}/base_solution.json")
cases = []


def write(name, text):
    with open(os.path.join(HERE, name), "w", encoding="utf-8", newline="") as f:
        f.write(text)


def scen(name, edit, fragment, base=S1, exit=2, args=("solve", "{file}", "--quiet")):
    s = copy.deepcopy(base)
    edit(s)
    write(name, json.dumps(s, indent=1))
    cases.append({"file": name, "args": list(args), "exit": exit, "message": fragment})


def sol(name, edit, fragment, exit=2, args=("check", "scenarios/scenario1.json", "{file}")):
    s = copy.deepcopy(SOL)
    edit(s)
    write(name, json.dumps(s, indent=1))
    cases.append({"file": name, "args": list(args), "exit": exit, "message": fragment})


def raw(name, text, fragment, args, exit=2):
    write(name, text)
    cases.append({"file": name, "args": list(args), "exit": exit, "message": fragment})


def setp(path, value):
    def edit(s):
        d = s
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = value
    return edit


# ------------------------------------------------------------ scenarios
scen("s_gravity_tiny.json", setp(["gravity"], 1e-300), "gravity: 1e-300 is outside the plausible gravity")
scen("s_gravity_zero.json", setp(["gravity"], 0.0), "gravity: 0 must be positive")
scen("s_weight_huge.json", setp(["weights", "time"], 1e300), "weights.time: 1e300 is outside the allowed weights")
scen("s_weight_negative.json", setp(["weights", "radar"], -1.0), "weights.radar: -1 must not be negative")
scen("s_safety_radius_huge.json", setp(["safety_radius"], 1e7), "safety_radius: 10000000 m is not smaller than the diagonal")
scen("s_target_deep.json", lambda s: s["targets"][0]["position"].__setitem__(2, -100000.0), "targets[0].position[2]: target height -100000 m")
scen("s_target_above_release.json", lambda s: s["targets"][0]["position"].__setitem__(2, 3000.0), "is not below weapon.release_altitude")
scen("s_aar_outside_area.json", lambda s: s["targets"][0]["position"].__setitem__(0, 50000.0), "vehicles[0].attack_heading_deg: the AAR box of UCAV1")
scen("s_start_too_close.json", setp(["vehicles", 1, "initial_position"], [10100.0, 2000.0, 2000.0]), "vehicles[1].initial_position: UCAV2 starts 100.0 m from UCAV1")
scen("s_control_points_2e40.json", setp(["discretization", "control_points"], 2**40), "discretization.control_points: 1099511627776 exceeds the limit of 500")
def nc(n):
    def edit(s):
        s["discretization"]["collocation_intervals"] = n
        s["discretization"]["multiresolution"] = [n]
    return edit
scen("s_intervals_2e32.json", nc(2**32), "discretization.collocation_intervals: 4294967296 exceeds the limit of 5000")
scen("s_intervals_100000.json", nc(100000), "would need about 1.9 GB of memory")
def many_vehicles(s):
    v0 = s["vehicles"][0]
    s["vehicles"] = []
    for i in range(200):
        v = copy.deepcopy(v0)
        v["name"] = f"U{i}"
        v["initial_position"] = [200.0 + 140.0 * i, 1000.0, 2000.0]
        s["vehicles"].append(v)
scen("s_vehicles_200.json", many_vehicles, "vehicles: 200 vehicles exceed the limit of 64")
scen("s_control_points_4.json", setp(["discretization", "control_points"], 4), "collision terms need at least 6")
scen("s_control_points_5.json", setp(["discretization", "control_points"], 5), "collision terms need at least 6")
scen("s_control_points_3.json", setp(["discretization", "control_points"], 3), "fewer than degree + 1 = 4")
scen("s_interval_1e6.json", setp(["timing", "interval_s"], 1e6), "timing.interval_s: 1000000 s cannot be met", base=S2)
scen("s_interval_negative.json", setp(["timing", "interval_s"], -30.0), "timing.interval_s: -30 must not be negative", base=S2)
def near_aar(s):
    # UCAV2 starts 150 m short of its AAR centre: 10 Gamma = 25 s, while
    # UCAV1 needs at least 90 s
    s["vehicles"][1]["initial_position"] = [14439.98, 34821.02, 2000.0]
scen("s_simultaneous_impossible.json", near_aar, "simultaneous arrival is impossible")
scen("s_release_speed.json", setp(["weapon", "release_speed"], 1000.0), "weapon.release_speed: 1000 is outside limits.v")
scen("s_release_gamma.json", setp(["weapon", "release_gamma_deg"], 89.5), "weapon.release_gamma_deg: 89.5 is outside limits.gamma_deg")
scen("s_release_altitude.json", setp(["weapon", "release_altitude"], 9000.0), "weapon.release_altitude: 9000 is outside limits.h")
scen("s_unknown_key.json", setp(["frobnicate"], 1), "unknown field `frobnicate`")
scen("s_missing_key.json", lambda s: s.pop("gravity"), "missing field `gravity`")
scen("s_degree_4.json", setp(["discretization", "degree"], 4), "discretization.degree: 4 is not supported")
scen("s_multiresolution.json", setp(["discretization", "multiresolution"], [50, 25, 100]), "discretization.multiresolution[1]")
scen("s_unknown_target.json", setp(["vehicles", 0, "target"], "T9"), "vehicles[0].target: \"T9\" is not a target")
scen("s_duplicate_vehicle.json", setp(["vehicles", 1, "name"], "UCAV1"), "duplicate name \"UCAV1\"")
scen("s_no_vehicles.json", setp(["vehicles"], []), "vehicles: no vehicles")
scen("s_start_in_threat.json", setp(["vehicles", 0, "initial_position"], [7500.0, 15000.0, 2000.0]), "is inside threat \"TH1\"")
scen("s_mu_90.json", setp(["limits", "mu_deg"], [-90.0, 90.0]), "limits.mu_deg[0]")
scen("s_speed_reversed.json", setp(["limits", "v"], [300.0, 60.0]), "limits.v: min 300 > max 60")
scen("s_speed_absurd.json", setp(["limits", "v"], [60.0, 1e9]), "limits.v[1]: 1000000000 is outside the plausible speeds")
scen("s_timing_kind.json", setp(["timing", "kind"], "whenever"), "timing.kind: \"whenever\" is not a timing kind")
scen("s_sample_row.json", setp(["weapon", "samples", 0], [0.1, 0.2]), "weapon.samples[0]: has 2 entries")
scen("s_sample_absurd.json", lambda s: s["weapon"]["samples"][0].__setitem__(1, 1e6), "weapon.samples[0][1]")
scen("s_coordinate_absurd.json", lambda s: s["threats"][0]["center"].__setitem__(0, 1e12), "threats[0].center[0]: 1000000000000 is outside the plausible coordinates")
scen("s_radar_exponent.json", setp(["radars", 0, "c1"], 1e3), "radars[0].c1: 1000 is outside the allowed radar exponents")
scen("s_area_empty.json", setp(["area", "x"], [0.0, 0.0]), "area.x: min 0 == max 0")
text = json.dumps(S1, indent=1)
raw("s_truncated.json", text[: len(text) // 2], "EOF while parsing", ["solve", "{file}", "--quiet"])
raw("s_empty.json", "", "EOF while parsing", ["solve", "{file}", "--quiet"])
raw("s_array.json", "[]", "invalid length 0, expected struct Scenario", ["solve", "{file}", "--quiet"])
raw("s_number_overflow.json", text.replace('"gravity": 9.81', '"gravity": 1e999'), "number out of range", ["solve", "{file}", "--quiet"])
with open(os.path.join(HERE, "s_utf16.json"), "wb") as f:
    f.write(text.encode("utf-16"))
cases.append({"file": "s_utf16.json", "args": ["solve", "{file}", "--quiet"], "exit": 2, "message": "valid UTF-8"})

# command-line values against the bundled scenario (no file of their own)
for args, fragment in [
    (["--option", "nonsense=1"], "unknown sqp option `nonsense` (known: qp, screening"),
    (["--option", "tol=abc"], "unknown sqp option `tol`"),
    (["--option", "qpp=dual"], "unknown sqp option `qpp`"),
    (["--option", "qp=primal"], "expected auto|active_set|ipm|clarabel|dual, got `primal`"),
    (["--option", "penalty_init=-1"], "expected real > 0"),
    (["--solver", "alm", "--option", "rho_factor=0.5"], "alm option `rho_factor`"),
    (["--solver", "alm", "--option", "qp=dual"], "unknown alm option `qp` (known: rho_init"),
    (["--control-points", str(2**40)], "exceeds the limit of 500"),
    (["--collocation", str(2**32)], "exceeds the limit of 5000"),
    (["--control-points", "5"], "collision terms need at least 6"),
]:
    cases.append({"file": None, "args": ["solve", "scenarios/scenario1.json", "--quiet"] + args, "exit": 2, "message": fragment})
for args, fragment in [
    (["--option", "tol=abc"], "ipopt option `tol`: expected real > 0, got `abc`"),
    (["--option", "nonsense=1"], "unknown ipopt option `nonsense`"),
    (["--option", "mu_strategy=fast"], "monotone|adaptive"),
]:
    cases.append({"file": None, "args": ["solve", "scenarios/scenario1.json", "--quiet", "--solver", "ipopt"] + args, "exit": 2, "message": fragment, "needs": "ipopt"})

# ------------------------------------------------------------ solutions
sol("sol_objective_wrong.json", setp(["objective"], -1e9), "objective: the file says -1000000000", exit=1)
sol("sol_hash_mismatch.json", setp(["scenario_sha256"], "sha256:" + "0" * 64), "scenario_sha256: the solution was computed for another content", exit=1)
def far_off(s):
    s["vehicles"][0]["control_points"] = [[x + 100000.0, y, h] for x, y, h in s["vehicles"][0]["control_points"]]
sol("sol_far_off.json", far_off, "violated condition(s)", exit=1)
sol("sol_objective_null.json", setp(["objective"], None), "invalid type: null")
sol("sol_missing_objective.json", lambda s: s.pop("objective"), "missing field `objective`")
sol("sol_other_scenario.json", setp(["scenario"], "scenario2"), "scenario: \"scenario2\" is not the scenario \"scenario1\"")
sol("sol_missing_vehicle.json", lambda s: s["vehicles"].pop(), "missing vehicle(s) of scenario1: UCAV2")
sol("sol_unknown_vehicle.json", setp(["vehicles", 1, "name"], "UCAV9"), "\"UCAV9\" is not a vehicle of scenario1")
sol("sol_duplicate_vehicle.json", setp(["vehicles", 1, "name"], "UCAV1"), "duplicate vehicle \"UCAV1\"")
sol("sol_degree_2.json", setp(["vehicles", 0, "degree"], 2), "vehicles[0].degree: 2 is not 3")
sol("sol_knots_short.json", lambda s: s["vehicles"][0]["knots"].pop(5), "vehicles[0].knots: has")
def dec(s):
    k = s["vehicles"][0]["knots"]
    k[5], k[6] = k[6], k[5]
sol("sol_knots_decreasing.json", dec, "is less than the previous knot")
sol("sol_knots_unclamped.json", lambda s: s["vehicles"][1]["knots"].__setitem__(3, 0.01), "vehicles[1].knots[3]: 0.01 must be 0")
def mult4(s):
    k = s["vehicles"][0]["knots"]
    for i in range(5, 8):
        k[i] = k[4]
sol("sol_knot_multiplicity_4.json", mult4, "is repeated more than 3 times")
def interior_zero(s):
    s["vehicles"][0]["knots"][4] = 0.0
sol("sol_interior_knot_zero.json", interior_zero, "must lie strictly inside (0, 1)")
sol("sol_duration_negative.json", setp(["vehicles", 0, "duration_s"], -5.0), "vehicles[0].duration_s: -5 must be positive")
sol("sol_duration_zero.json", setp(["vehicles", 1, "duration_s"], 0.0), "vehicles[1].duration_s: 0 must be positive")
def few(s):
    v = s["vehicles"][0]
    v["control_points"] = v["control_points"][:3]
    v["knots"] = [0, 0, 0, 0, 1, 1, 1]
sol("sol_three_control_points.json", few, "3 control points, a degree-3 B-spline needs at least 4")
sol("sol_point_2d.json", lambda s: s["vehicles"][0]["control_points"].__setitem__(3, [1.0, 2.0]), "invalid length 2, expected an array of length 3")
sol("sol_vehicles_not_list.json", setp(["vehicles"], {"UCAV1": 1}), "invalid type: map")
stext = json.dumps(SOL, indent=1)
raw("sol_truncated.json", stext[: len(stext) // 3], "EOF while parsing", ["check", "scenarios/scenario1.json", "{file}"])
raw("sol_number_overflow.json", stext.replace('"duration_s": ', '"duration_s": 1e999, "x": ', 1), "number out of range", ["check", "scenarios/scenario1.json", "{file}"])
raw("sol_empty.json", "", "EOF while parsing", ["check", "scenarios/scenario1.json", "{file}"])
cases.append({"file": None, "args": ["check", "scenarios/scenario1.json", "tests/bad_inputs/no_such_file.json"], "exit": 2, "message": "no_such_file.json"})
cases.append({"file": None, "args": ["check", "scenarios/scenario1.json", f"{REL}/base_solution.json", "--collocation", "0"], "exit": 2, "message": "--collocation must be at least 1"})
# a solution against a scenario that fails validation
cases.append({"file": None, "args": ["check", f"{REL}/s_gravity_tiny.json", f"{REL}/base_solution.json"], "exit": 2, "message": "gravity"})


# ------------------------------------------------------------ controls (exit 0)
def boehm(knots, cps, u):
    """Insert knot u once (cubic)."""
    p = 3
    k = max(i for i in range(len(knots) - 1) if knots[i] <= u < knots[i + 1])
    q = []
    for i in range(len(cps) + 1):
        if i <= k - p:
            q.append(cps[i])
        elif i > k:
            q.append(cps[i - 1])
        else:
            a = (u - knots[i]) / (knots[i + p] - knots[i])
            q.append([(1 - a) * x + a * y for x, y in zip(cps[i - 1], cps[i])])
    return knots[: k + 1] + [u] + knots[k + 1 :], q


def inserted(s):
    for v in s["vehicles"]:
        for u in (0.3, 0.3, 0.61):
            v["knots"], v["control_points"] = boehm(v["knots"], v["control_points"], u)
sol("ok_knots_inserted.json", inserted, "check holds", exit=0)
sol("ok_no_hash.json", lambda s: s.pop("scenario_sha256"), "has no `scenario_sha256` key", exit=0)
raw("ok_bom_solution.json", "\ufeff" + stext, "check holds", ["check", "scenarios/scenario1.json", "{file}"], exit=0)
raw("ok_bom_scenario.json", "\ufeff" + text, "check holds", ["check", "{file}", f"{REL}/base_solution.json"], exit=0)
cases.append({"file": None, "args": ["check", "scenarios/scenario1.json", f"{REL}/base_solution.json"], "exit": 0, "message": "check holds"})
cases.append({"file": None, "args": ["plot", "scenarios/scenario1.json", f"{REL}/alm_solution.json", "--out", "{tmp}"], "exit": 0, "message": "convergence.svg"})
cases.append({"file": None, "args": ["plot", "scenarios/scenario1.json", f"{REL}/base_solution.json", "--out", "{tmp}"], "exit": 0, "message": "convergence.svg not drawn: the file has no `stages` key"})

with open(os.path.join(HERE, "catalogue.json"), "w") as f:
    json.dump(cases, f, indent=1)
    f.write("\n")
print(len(cases), "cases,", len([c for c in cases if c["file"]]), "files")
