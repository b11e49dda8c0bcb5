"""Terms without Rust: symbolic expressions (`ctp.state()`, `ctp.pair()`),
constraints and costs added to a scenario, and the `ctp.solve` keyword
arguments `options`, `separation_margin`, `time_limit`."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

import ctp

ROOT = Path(__file__).resolve().parents[2]
SC1 = ROOT / "scenarios" / "scenario1.json"


@pytest.fixture
def sc():
    return ctp.Scenario.load(SC1)


@pytest.fixture
def s():
    return ctp.state()


# -- rendering ---------------------------------------------------------------


def test_expressions_render_to_scenario_text(s):
    assert str(s.v - (150 + 0.02 * s.h)) == "v - (150 + 0.02*h)"
    assert str(s.n_h**2) == "n_h^2"
    assert str(-s.v**2) == "-v^2"
    assert str((-s.v) ** 2) == "(-v)^2"
    assert str(2**s.t) == "2^t"
    assert str(s.x ** s.y ** 2) == "x^y^2"
    assert str((s.x**s.y) ** 2) == "(x^y)^2"
    assert str((s.x - 1) / (s.y * 2)) == "(x - 1)/(y*2)"
    assert str(1 - (s.x - s.y)) == "1 - (x - y)"
    assert str(s.x / s.y / s.h) == "x/y/h"
    assert str(s.x / (s.y / s.h)) == "x/(y/h)"
    assert str(ctp.sqrt(s.vx**2 + s.vy**2)) == "sqrt(vx^2 + vy^2)"
    assert str(abs(s.B)) == "abs(B)"
    assert str(ctp.atan2(s.vy, s.vx)) == "atan2(vy, vx)"
    assert str(ctp.max(s.v, 100) + ctp.min(0, s.gamma)) == "max(v, 100) + min(0, gamma)"
    assert str(ctp.exp(-s.h / 1000)) == "exp(-h/1000)"
    assert str(s.A * ctp.sin(0.5) - s.B * ctp.cos(0.5)) == "A*sin(0.5) - B*cos(0.5)"
    assert str(0.1 + s.x) == "0.1 + x"
    assert str(s.x - (-3.0)) == "x - -3"
    # numbers are exact: 0.1 + 0.2 as Python computes it
    assert str(s.x + (0.1 + 0.2)) == "x + 0.30000000000000004"
    # numpy scalars are numbers
    assert str(np.float64(0.02) * s.h) == "0.02*h"
    assert str(s.h * np.int64(3)) == "h*3"
    # parsing text gives the same rendering
    assert str(ctp.Expr("v-(150+0.02*h)")) == "v - (150 + 0.02*h)"
    assert repr(s.v + 1) == 'ctp.Expr("v + 1")'


def test_comparisons_make_constraints(s):
    c = s.v >= 150 + 0.02 * s.h
    assert (c.expr, c.lower, c.upper) == ("v - (150 + 0.02*h)", 0.0, None)
    c = s.v >= 150
    assert (c.expr, c.lower, c.upper) == ("v", 150.0, None)
    c = 150 <= s.v  # reflected
    assert (c.expr, c.lower, c.upper) == ("v", 150.0, None)
    c = s.h <= 8000
    assert (c.expr, c.lower, c.upper) == ("h", None, 8000.0)
    c = s.v == 200
    assert (c.expr, c.lower, c.upper) == ("v", 200.0, 200.0)
    c = ctp.bounded(150, s.v, 300)
    assert (c.expr, c.lower, c.upper) == ("v", 150.0, 300.0)
    assert "lower=150.0" in repr(c)


def test_expression_errors(s):
    with pytest.raises(AttributeError, match=r"unknown symbol 'vv'; known: t, T, x, y, h"):
        s.vv
    a, b = ctp.pair()
    with pytest.raises(AttributeError, match=r"unknown symbol 'a.v'; known: t, T, x, y, h"):
        a.v
    with pytest.raises(ValueError, match="not a finite number"):
        s.v >= float("nan")
    with pytest.raises(ValueError, match="not a finite number"):
        s.v * math.inf
    with pytest.raises(TypeError, match="no truth value"):
        bool(s.v >= 1)
    with pytest.raises(TypeError, match="chained comparisons"):
        150 <= s.v <= 300
    with pytest.raises(TypeError, match="'!=' is not a constraint"):
        s.v != 1
    with pytest.raises(TypeError):
        s.v + "h"
    with pytest.raises(ValueError, match=r"expected ',' or '\)', found end of expression at 10..10"):
        ctp.Expr("sqrt(v + 1")


# -- scenario terms ----------------------------------------------------------

SPEED_FLOOR = {
    "name": "speed_floor",
    "kind": "path",
    "expr": "v - (150 + 0.02*h)",
    "lower": 0.0,
    "units": "m/s",
}
LOAD = {"name": "load", "kind": "running_cost", "expr": "n_h^2", "weight": 0.01}


def test_python_terms_equal_json_terms(sc, s):
    sc.add_path_constraint("speed_floor", s.v >= 150 + 0.02 * s.h, units="m/s")
    sc.add_cost("load", s.n_h**2, kind="running", weight=0.01)
    assert sc.terms == [SPEED_FLOOR, LOAD]
    # the same scenario written as JSON
    d = json.loads(SC1.read_text())
    d["terms"] = [SPEED_FLOOR, LOAD]
    from_json = ctp.Scenario.from_dict(d)
    assert from_json == sc
    assert ctp.Scenario.from_json(sc.to_json()) == sc
    assert sc.to_dict()["terms"] == [SPEED_FLOOR, LOAD]
    sc.remove_term("load")
    assert [t["name"] for t in sc.terms] == ["speed_floor"]
    with pytest.raises(ctp.ScenarioError, match=r"terms: \"load\" is not a term \(known: speed_floor\)"):
        sc.remove_term("load")


def test_term_options_and_pairwise(sc, s):
    sc.add_constraint(
        "ceiling",
        s.h <= ctp.constant("h_max"),
        kind="path",
        units="m",
        vehicles=["UCAV2"],
        constants={"h_max": 7500},
    )
    sc.add_constraint("arrive_level", s.gamma == 0, kind="terminal", units="rad")
    sc.add_cost("late", s.T / 100, kind="terminal", weight=2.0)
    sc.add_cost("slow", (s.T / 100) ** 2, kind="duration", weight=0.1)
    with pytest.raises(ctp.ScenarioError, match="a duration_cost reads the duration T only"):
        sc.add_cost("bad", s.T + s.h, kind="duration")
    a, b = ctp.pair()
    sep = (a.x - b.x) ** 2 + (a.y - b.y) ** 2 >= ctp.constant("d") ** 2
    assert sep.expr == "(a.x - b.x)^2 + (a.y - b.y)^2 - d^2"
    sc.add_constraint("sep", sep, kind="pairwise", units="m^2", constants={"d": 1500})
    t = {x["name"]: x for x in sc.terms}
    assert t["ceiling"] == {
        "name": "ceiling",
        "kind": "path",
        "expr": "h - h_max",
        "upper": 0.0,
        "units": "m",
        "vehicles": ["UCAV2"],
        "constants": {"h_max": 7500.0},
    }
    assert t["arrive_level"]["lower"] == t["arrive_level"]["upper"] == 0.0
    assert t["late"] == {"name": "late", "kind": "terminal_cost", "expr": "T/100", "weight": 2.0}
    assert t["slow"] == {"name": "slow", "kind": "duration_cost", "expr": "(T/100)^2", "weight": 0.1}
    assert t["sep"]["kind"] == "pairwise"
    assert ctp.Scenario.from_json(sc.to_json()) == sc


def test_term_validation_errors_leave_the_scenario_unchanged(sc, s):
    sc.add_path_constraint("speed_floor", s.v >= 150, units="m/s")
    before = sc.copy()
    with pytest.raises(ctp.ScenarioError, match=r"terms\[1\]: term 'c': unknown units 'mph'"):
        sc.add_path_constraint("c", s.v >= 1, units="mph")
    with pytest.raises(
        ctp.ScenarioError,
        match=r"terms\[1\]: term 'x': unknown symbol 'vv' at 0..2; known: t, T, x",
    ):
        sc.add_cost("x", "vv^2")
    with pytest.raises(ctp.ScenarioError, match=r"duplicate name \(first at terms\[0\]\)"):
        sc.add_path_constraint("speed_floor", s.v >= 1)
    with pytest.raises(ctp.ScenarioError, match=r"vehicles: 'UCAV9' is not a vehicle"):
        sc.add_path_constraint("c", s.v >= 1, vehicles=["UCAV9"])
    with pytest.raises(ctp.ScenarioError, match=r"unknown symbol 'k' at 9..10"):
        sc.add_path_constraint("c", s.v >= 1 + ctp.constant("k"))
    with pytest.raises(ValueError, match="not a constraint kind"):
        sc.add_constraint("c", s.v >= 1, kind="running")
    with pytest.raises(ValueError, match="not a cost kind"):
        sc.add_cost("c", s.v, kind="path")
    with pytest.raises(TypeError, match="must be a ctp.Constraint"):
        sc.add_path_constraint("c", s.v)
    assert sc == before


# -- solve keyword arguments -------------------------------------------------

TINY = dict(collocation=10, control_points=8, multiresolution=False, refine=False)


def test_solve_options_reach_the_backend():
    # a bad value or an unknown key is an error listing the known keys
    with pytest.raises(ctp.SolverError, match=r"expected auto\|active_set\|ipm\|clarabel\|dual, got `bogus`"):
        ctp.solve(SC1, options={"qp": "bogus"}, max_iter=2, **TINY)
    with pytest.raises(ctp.SolverError, match="unknown sqp option `nonsense`"):
        ctp.solve(SC1, options={"nonsense": "1"}, max_iter=2, **TINY)
    r = ctp.solve(SC1, options={"qp": "clarabel"}, max_iter=2, **TINY)
    # max_iter bounds every NLP solve; without refinement only the re-solves
    # for screened rows that came within reach may follow the grid
    assert all(st["iterations"] <= 2 for st in r.stages)
    assert all(st["kind"] == "refine" and st["extra_points"] == 0 for st in r.stages[1:])


def test_solve_time_limit_and_separation_margin():
    r = ctp.solve(SC1, time_limit=1e-9, **TINY)
    assert r.status == "time_limit"
    r = ctp.solve(SC1, separation_margin=float("inf"), max_iter=2, **TINY)
    assert all(st["iterations"] <= 2 for st in r.stages)
    with pytest.raises(ValueError, match="separation_margin"):
        ctp.solve(SC1, separation_margin=-1.0, **TINY)
    with pytest.raises(ValueError, match="time_limit"):
        ctp.solve(SC1, time_limit=0.0, **TINY)
