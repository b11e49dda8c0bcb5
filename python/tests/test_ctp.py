"""Tests of the Python module `ctp` (ctp-python) against the `ctp` command.

The CLI binary is `target/release/ctp` (built by .ci/run before these tests;
built here with `cargo build --release --bin ctp` only if missing), or the
path in the environment variable CTP_BIN.
"""

import json
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import ctp

ROOT = Path(__file__).resolve().parents[2]
SC1 = ROOT / "scenarios" / "scenario1.json"
SAMPLE_KEYS = ["t", "x", "y", "h", "v", "gamma", "psi", "mu", "n_x", "n_h"]
ITER_KEYS = {
    "iter",
    "objective",
    "primal_infeasibility",
    "dual_infeasibility",
    "step_length",
    "penalty",
    "elapsed_s",
}
# Wall-clock figures: the only keys of a solution file that may differ
# between two runs of the same solve.
TIMING_KEYS = {"solve_time_s", "eval_time_s", "elapsed_s"}


@pytest.fixture(scope="session")
def cli():
    path = Path(os.environ.get("CTP_BIN", ROOT / "target" / "release" / "ctp"))
    if not path.exists():
        subprocess.run(["cargo", "build", "--release", "--bin", "ctp"], cwd=ROOT, check=True)
    assert path.exists(), path

    def run(*args):
        return subprocess.run([str(path), *map(str, args)], cwd=ROOT, capture_output=True, text=True)

    return run


@pytest.fixture(scope="session")
def cli_solution(cli, tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "scenario1.json"
    p = cli("solve", SC1, "--quiet", "--out", out)
    assert p.returncode == 0, p.stderr
    return out


def strip_timing(v):
    if isinstance(v, dict):
        return {k: strip_timing(x) for k, x in v.items() if k not in TIMING_KEYS}
    if isinstance(v, list):
        return [strip_timing(x) for x in v]
    return v


def same(a, b):
    """Equal, with NaN equal to NaN."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def cli_error(cli, *args):
    """The message of `ctp: error: <message>` and the exit code."""
    p = cli(*args)
    lines = p.stderr.strip().splitlines()
    assert lines and lines[-1].startswith("ctp: error: "), p.stderr
    return lines[-1][len("ctp: error: ") :], p.returncode


# ---------------------------------------------------------------- solve


def test_scenario1_matches_cli_bit_for_bit(result1, cli_solution):
    cli_file = json.loads(cli_solution.read_text())
    py_file = json.loads(result1.to_json())
    # objective, durations, knots, control points, samples, check figures,
    # per-stage iterations / objectives / statuses and the iteration
    # histories: all equal exactly (json floats round-trip).
    assert py_file["objective"] == cli_file["objective"]
    assert len(py_file["vehicles"]) == len(cli_file["vehicles"]) == 2
    for pv, cv in zip(py_file["vehicles"], cli_file["vehicles"]):
        assert pv["name"] == cv["name"]
        assert pv["duration_s"] == cv["duration_s"]
        assert pv["knots"] == cv["knots"]
        assert pv["control_points"] == cv["control_points"]
        assert pv["samples"] == cv["samples"]
    assert py_file["check"] == cli_file["check"]
    assert strip_timing(py_file) == strip_timing(cli_file)
    # the Result's own figures are the file's
    assert result1.objective == cli_file["objective"]
    assert [v["arrival_s"] for v in result1.vehicles] == [v["duration_s"] for v in cli_file["vehicles"]]
    assert result1.status == cli_file["status"] == "converged"
    assert result1.refinement_points == cli_file["refinement_points"]


def test_save_writes_the_cli_file_format(result1, tmp_path):
    path = tmp_path / "sol.json"
    result1.save(path)
    text = path.read_text()
    assert text == result1.to_json() + "\n"
    assert json.loads(text) == result1.to_dict()


def test_result_figures(result1, scenario1):
    r = result1
    assert r.success is True
    assert r.status == "converged"
    assert r.solver == "sqp" and r.formulation == "flat"
    assert r.check["holds"] is True
    assert r.objective == r.check["objective"]
    assert [v["name"] for v in r.vehicles] == scenario1.vehicle_names == ["UCAV1", "UCAV2"]
    for v in r.vehicles:
        assert set(v) == {"name", "arrival_s", "gamma_s", "mean_detection", "damage", "integration_deviation_m"}
        assert 60 < v["arrival_s"] < 1000
        assert 0 <= v["mean_detection"] <= 1 and 0 <= v["damage"] <= 1
    safety = scenario1.to_dict()["safety_radius"]
    assert r.min_separation_m >= safety - 0.01
    assert 0 <= r.max_violation <= r.check["tolerance"]
    assert r.iterations == sum(s["iterations"] for s in r.stages) > 0
    assert r.solve_time_s > 0
    assert len(r.sizes) == 4 and r.sizes[0] > 0
    assert r.scenario == scenario1
    assert "converged" in repr(r)


def test_samples_shapes_and_units(result1, scenario1):
    d = scenario1.to_dict()
    lim = d["limits"]
    for j, veh in enumerate(d["vehicles"]):
        s = result1.samples(veh["name"])
        assert list(s) == SAMPLE_KEYS
        for k in SAMPLE_KEYS:
            assert isinstance(s[k], np.ndarray)
            assert s[k].dtype == np.float64 and s[k].shape == (201,)
        T = result1.vehicles[j]["arrival_s"]
        assert s["t"][0] == 0.0 and s["t"][-1] == T
        assert np.all(np.diff(s["t"]) > 0)
        # SI units: metres and m/s, not the NLP's km and 100 m/s
        assert s["x"][0] == pytest.approx(veh["initial_position"][0], abs=1e-6)
        assert s["y"][0] == pytest.approx(veh["initial_position"][1], abs=1e-6)
        assert s["h"][0] == pytest.approx(veh["initial_position"][2], abs=1e-6)
        assert s["h"][0] == pytest.approx(2000.0, abs=1e-6)
        assert s["v"][0] == pytest.approx(veh["initial_speed"], abs=1e-6)
        assert np.all(s["v"] >= lim["v"][0] - 1e-3) and np.all(s["v"] <= lim["v"][1] + 1e-3)
        assert np.all(s["h"] >= lim["h"][0] - 0.01) and np.all(s["h"] <= lim["h"][1] + 0.01)
        g = np.radians(lim["gamma_deg"])
        assert np.all(s["gamma"] >= g[0] - 1e-5) and np.all(s["gamma"] <= g[1] + 1e-5)
        mu = np.radians(lim["mu_deg"])
        assert np.all(np.abs(s["mu"]) <= mu[1] + 1e-5)
        assert np.all(s["n_x"] >= lim["n_x"][0] - 1e-5) and np.all(s["n_x"] <= lim["n_x"][1] + 1e-5)
        assert np.all(s["n_h"] >= lim["n_h"][0] - 1e-5) and np.all(s["n_h"] <= lim["n_h"][1] + 1e-5)
        # the speed really is the derivative of the sampled position
        dt = np.diff(s["t"])
        ds = np.hypot(np.hypot(np.diff(s["x"]), np.diff(s["y"])), np.diff(s["h"]))
        vmid = 0.5 * (s["v"][1:] + s["v"][:-1])
        assert np.max(np.abs(ds / dt - vmid)) < 0.5
        # by index = by name; the file's samples are the same numbers
        by_index = result1.samples(j)
        assert all(np.array_equal(by_index[k], s[k]) for k in SAMPLE_KEYS)
        in_file = result1.to_dict()["vehicles"][j]["samples"]
        assert all(in_file[k] == s[k].tolist() for k in SAMPLE_KEYS)
    small = result1.samples("UCAV2", n=11)
    assert all(small[k].shape == (11,) for k in SAMPLE_KEYS)
    assert small["t"][-1] == result1.vehicles[1]["arrival_s"]
    with pytest.raises(ValueError, match="at least 2"):
        result1.samples("UCAV1", n=1)
    with pytest.raises(ValueError, match="not a vehicle"):
        result1.samples("UCAV9")
    with pytest.raises(IndexError):
        result1.samples(5)


@pytest.mark.parametrize("solver", ctp.available_solvers())
def test_history_records_for_every_backend(scenario1, solver):
    r = ctp.solve(scenario1, solver=solver, collocation=10, multiresolution=False, refine=False, max_iter=5)
    assert r.solver == solver
    # one grid; without refinement only collision-row stages may follow
    assert r.stages[0]["kind"] == "grid" and r.stages[0]["collocation_intervals"] == 10
    assert all(st["kind"] == "refine" and st["extra_points"] == 0 for st in r.stages[1:])
    hist = r.history
    assert len(hist) == r.iterations + len(r.stages)
    k = 0
    for i, st in enumerate(r.stages):
        assert 1 <= st["iterations"] <= 5
        # one record per iteration plus the starting point (iter 0)
        assert len(st["history"]) == st["iterations"] + 1
        for it, rec in enumerate(st["history"]):
            assert set(rec) == ITER_KEYS
            assert rec["iter"] == it
            assert all(isinstance(rec[key], float) for key in ITER_KEYS - {"iter"})
            # (NaN-aware: the ALM reports no dual infeasibility at iter 0)
            assert same(hist[k], {"stage": i, "kind": st["kind"], **rec})
            k += 1
        assert st["history"][0]["step_length"] == 0.0
        assert st["history"][-1]["objective"] == st["objective"]
        el = [rec["elapsed_s"] for rec in st["history"]]
        assert el == sorted(el)


def test_history_is_flat_over_stages(result1):
    stages = result1.stages
    assert len(stages) >= 2 and stages[0]["kind"] == "grid" and stages[-1]["kind"] == "refine"
    hist = result1.history
    assert len(hist) == sum(len(s["history"]) for s in stages) == result1.iterations + len(stages)
    k = 0
    for i, st in enumerate(stages):
        for rec in st["history"]:
            assert same(hist[k], {"stage": i, "kind": st["kind"], **rec})
            k += 1
    assert [s["collocation_intervals"] for s in stages if s["kind"] == "grid"] == [25, 50, 100]


def test_available_solvers(scenario1):
    solvers = ctp.available_solvers()
    assert solvers[0] == "sqp" and "alm" in solvers
    assert set(solvers) <= {"sqp", "ipopt", "alm"}
    if "ipopt" not in solvers:
        with pytest.raises(ctp.SolverError, match="solver: solver `ipopt` is not compiled in"):
            ctp.solve(scenario1, solver="ipopt")


def test_gil_is_released_during_solve(scenario1):
    ticks = 0
    done = threading.Event()
    out = {}

    def work():
        out["r"] = ctp.solve(scenario1, collocation=20, multiresolution=False, refine=False, max_iter=40)
        done.set()

    th = threading.Thread(target=work)
    t0 = time.perf_counter()
    th.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.002)
    th.join()
    elapsed = time.perf_counter() - t0
    assert elapsed > 0.05
    # with the GIL held the main thread would not run until the solve ends
    assert ticks > 10
    # the same figures as a solve on the main thread
    same = ctp.solve(scenario1, collocation=20, multiresolution=False, refine=False, max_iter=40)
    assert same.objective == out["r"].objective
    assert strip_timing(same.stages) == strip_timing(out["r"].stages)


# ---------------------------------------------------------------- errors


def bad_scenario(tmp_path, edit, name="bad.json"):
    d = json.loads(SC1.read_text())
    edit(d)
    path = tmp_path / name
    path.write_text(json.dumps(d, indent=2))
    return d, path


def test_exception_hierarchy():
    for e in (ctp.ScenarioError, ctp.SolutionError, ctp.ModelError, ctp.SolverError, ctp.UsageError, ctp.OutputError):
        assert issubclass(e, ctp.CtpError)
    assert issubclass(ctp.CtpError, ValueError)


def test_bad_scenario_raises_the_cli_message(tmp_path, cli):
    d, path = bad_scenario(tmp_path, lambda d: d["vehicles"][1].update(target="T9"))
    msg, code = cli_error(cli, "solve", path, "--quiet")
    assert code == 2
    assert msg.startswith("scenario: vehicles[1].target")
    with pytest.raises(ctp.ScenarioError) as e:
        ctp.Scenario.load(str(path))
    assert str(e.value) == msg
    with pytest.raises(ctp.ScenarioError) as e:
        ctp.solve(str(path))
    assert str(e.value) == msg
    with pytest.raises(ctp.ScenarioError) as e:
        ctp.Scenario.from_dict(d)
    assert str(e.value) == msg  # validation messages carry no file name


def test_schema_error_raises_the_cli_message(tmp_path, cli):
    _, path = bad_scenario(tmp_path, lambda d: d["weights"].update(speed=1.0))
    msg, code = cli_error(cli, "solve", path, "--quiet")
    assert code == 2 and "unknown field `speed`" in msg
    with pytest.raises(ctp.ScenarioError) as e:
        ctp.Scenario.load(str(path))
    assert str(e.value) == msg
    with pytest.raises(ctp.ScenarioError, match="unknown field `speed`"):
        ctp.Scenario.from_json(path.read_text())
    missing = tmp_path / "missing.json"
    msg, code = cli_error(cli, "solve", missing)
    with pytest.raises(ctp.ScenarioError) as e:
        ctp.Scenario.load(str(missing))
    assert str(e.value) == msg and msg.startswith("scenario: cannot read scenario file")


def test_bad_options_raise_the_cli_message(scenario1, cli):
    cases = [
        (dict(solver="nope"), ["--solver", "nope"], ctp.SolverError),
        (dict(max_iter=0), ["--max-iter", "0"], ctp.SolverError),
        (dict(collocation=0), ["--collocation", "0"], ctp.UsageError),
        (dict(formulation="spectral"), ["--formulation", "spectral"], ctp.UsageError),
    ]
    for kwargs, flags, exc in cases:
        msg, code = cli_error(cli, "solve", SC1, "--quiet", *flags)
        assert code == 2
        with pytest.raises(exc) as e:
            ctp.solve(scenario1, **kwargs)
        if kwargs.get("solver") == "nope":
            # the same message up to the list of known backends: the `ctp`
            # binary also knows the external adapters by name (ctp::registry),
            # the module only the built-in ones
            head = "solver: unknown solver `nope` (known: sqp, ipopt, alm"
            assert str(e.value).startswith(head) and msg.startswith(head), (str(e.value), msg)
        else:
            assert str(e.value) == msg
    with pytest.raises(ctp.SolverError, match="feasibility_tol"):
        ctp.solve(scenario1, tol=-1.0)
    with pytest.raises(TypeError):
        ctp.solve(42)


# ---------------------------------------------------------------- scenarios


def test_scenario_round_trip(scenario1):
    d = scenario1.to_dict()
    assert d == json.loads(SC1.read_text())
    assert ctp.Scenario.from_dict(d) == scenario1
    assert ctp.Scenario.from_json(scenario1.to_json()) == scenario1
    assert scenario1.name == "scenario1"
    assert scenario1.collocation_intervals == 100 and scenario1.control_points == 20
    # numpy values are accepted in dicts
    d["threats"][0]["center"] = np.array(d["threats"][0]["center"])
    d["safety_radius"] = np.float64(d["safety_radius"])
    assert ctp.Scenario.from_dict(d) == scenario1


def test_scenario_helpers(scenario1, tmp_path):
    sc = scenario1.copy()
    sc.move_threat("TH1", [7000.0, 14000.0, 0.0], radius=3000.0)
    th = sc.to_dict()["threats"][0]
    assert th == {"name": "TH1", "center": [7000.0, 14000.0, 0.0], "radius": 3000.0}
    assert scenario1.to_dict()["threats"][0]["center"] == [7500.0, 15000.0, 0.0]
    sc.move_radar(sc.to_dict()["radars"][0]["name"], [1.0, 2.0, 3.0])
    assert sc.to_dict()["radars"][0]["position"] == [1.0, 2.0, 3.0]
    nfz = sc.to_dict()["no_fly_zones"][0]["name"]
    sc.move_no_fly_zone(nfz, [100.0, 200.0])
    assert sc.to_dict()["no_fly_zones"][0]["center"] == [100.0, 200.0]
    sc.set_collocation(40)
    assert sc.collocation_intervals == 40
    assert sc.to_dict()["discretization"]["multiresolution"] == [25, 40]
    sc.set_control_points(12)
    assert sc.control_points == 12
    with pytest.raises(ctp.ScenarioError, match='"TH9" is not a threat'):
        sc.move_threat("TH9", [0.0, 0.0, 0.0])
    before = sc.to_dict()
    with pytest.raises(ctp.ScenarioError, match=r"threats\[0\]\.radius"):
        sc.move_threat("TH1", [0.0, 0.0, 0.0], radius=-1.0)
    with pytest.raises(ctp.ScenarioError, match="collocation_intervals"):
        sc.set_collocation(0)
    assert sc.to_dict() == before  # failed edits change nothing
    path = tmp_path / "moved.json"
    sc.save(path)
    assert ctp.Scenario.load(path) == sc


def test_set_collocation_equals_the_option(scenario1):
    sc = scenario1.copy()
    sc.set_collocation(12)
    opts = dict(multiresolution=False, refine=False, max_iter=15)
    a = ctp.solve(sc, **opts)
    b = ctp.solve(scenario1, collocation=12, **opts)
    assert a.stages[0]["collocation_intervals"] == 12
    assert strip_timing(a.stages) == strip_timing(b.stages)
    assert a.objective == b.objective


# ---------------------------------------------------------------- check


def test_check_matches_the_cli(scenario1, cli, cli_solution, result1):
    p = cli("check", SC1, cli_solution, "--json")
    assert p.returncode == 0, p.stderr
    want = json.loads(p.stdout)
    got = ctp.check(scenario1, str(cli_solution))
    assert got.pop("holds") is True
    # the same report, as JSON sees it (a pair is a tuple in Python)
    assert json.loads(json.dumps(got)) == want
    text = cli_solution.read_text()
    for sol in (cli_solution, text, json.loads(text), result1):
        rep = ctp.check(str(SC1), sol)
        assert rep["holds"] is True and rep["objective"] == want["objective"]


def test_check_bad_solution_raises_the_cli_message(scenario1, cli, cli_solution, tmp_path):
    d = json.loads(cli_solution.read_text())
    d["vehicles"][0]["name"] = "UCAV7"
    path = tmp_path / "wrong.json"
    path.write_text(json.dumps(d))
    msg, code = cli_error(cli, "check", SC1, path)
    assert code == 2 and msg.startswith("solution: vehicles[0].name")
    with pytest.raises(ctp.SolutionError) as e:
        ctp.check(scenario1, str(path))
    assert str(e.value) == msg
    with pytest.raises(ctp.SolutionError) as e:
        ctp.check(scenario1, d)
    assert str(e.value) == msg
    # a solution that violates the constraints: check fails, holds is False
    d = json.loads(cli_solution.read_text())
    d["vehicles"][0]["duration_s"] *= 0.5
    rep = ctp.check(scenario1, d)
    assert rep["holds"] is False and rep["violations"]


def test_a_coarse_grid_budget_is_reported_and_does_not_decide(scenario1):
    # as `ctp solve --coarse-max-iter 5`: the first coarse grid stops at its
    # budget, which its stage says; the run's status is the final grid's
    r = ctp.solve(scenario1, coarse_max_iter=5)
    first = r.stages[0]
    assert first["warm_start_only"] is True and first["iterations"] == 5
    assert first["status"] == "iteration_limit"
    assert not any(s["warm_start_only"] for s in r.stages if s["kind"] == "refine")
    assert r.status == "converged" and r.success is True
