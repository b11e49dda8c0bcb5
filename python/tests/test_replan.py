"""Re-planning and warm starts from Python: `ctp.replan`, `ctp.solve(sc,
init=...)` and `Result.multipliers` (docs/replanning.md), against the
`ctp` command (CTP_BIN or target/release/ctp, as in test_ctp.py)."""

import json
import os
import subprocess
from pathlib import Path

import pytest

import ctp

ROOT = Path(__file__).resolve().parents[2]
SC1 = ROOT / "scenarios" / "scenario1.json"
POP = {"kind": "threat", "name": "POP1", "center": [13700, 19500, 0], "radius": 6500}


@pytest.fixture(scope="module")
def cli():
    path = Path(os.environ.get("CTP_BIN", ROOT / "target" / "release" / "ctp"))
    if not path.exists():
        subprocess.run(["cargo", "build", "--release", "--bin", "ctp"], cwd=ROOT, check=True)

    def run(*args):
        return subprocess.run([str(path), *map(str, args)], cwd=ROOT, capture_output=True, text=True)

    return run


@pytest.fixture(scope="module")
def plan():
    r = ctp.solve(SC1)
    assert r.success
    return r


def test_a_warm_start_from_a_result_reproduces_it(plan):
    w = ctp.solve(SC1, init=plan)
    assert w.success
    # the start is the optimum of the same NLP: its refinement rows are
    # carried by name with the multipliers
    assert w.iterations <= 2
    assert len(w.stages) == 1
    assert abs(w.objective - plan.objective) <= 1e-9 * plan.objective


def test_a_warm_start_from_a_solution_file(plan, tmp_path):
    p = tmp_path / "plan.json"
    plan.save(p)
    for init in (str(p), json.loads(p.read_text())):
        w = ctp.solve(SC1, init=init)
        assert w.success and w.iterations <= 2


def test_multipliers_by_row_name(plan):
    rows = plan.multipliers()
    assert rows and all(v != 0.0 for v in rows.values())
    # the same as the solution file's record
    assert rows == dict(plan.to_dict()["multipliers"]["rows"])
    n_c = plan.scenario.collocation_intervals
    grid = plan.multipliers("UCAV1.n_h")
    assert isinstance(grid, list) and len(grid) == n_c + 1
    # a family with a nonzero row on the grid gives its values there
    family = next(r.rsplit("[", 1)[0] for r in rows if r.endswith("]") and r.rsplit("[", 1)[1][:-1].isdigit())
    values = plan.multipliers(family)
    for k, v in enumerate(values):
        assert v == rows.get(f"{family}[{k}]", 0.0)
    assert isinstance(plan.multipliers("UCAV1.terminal.x"), float)
    with pytest.raises(KeyError, match="UCAV1.n_h"):
        plan.multipliers("UCAV1.no_such_row")


def test_replan_avoids_a_pop_up_threat_and_checks_against_its_parent(plan, cli, tmp_path):
    new = ctp.replan(plan, at=30.0, events=[POP])
    assert new.success
    rec = new.replan
    assert rec["record"]["at_s"] == 30.0 and rec["record"]["events"][0]["name"] == "POP1"
    assert not rec["parent_remainder_holds"]
    assert max(rec["junction"][k] for k in ("position", "velocity", "acceleration")) < 1e-9
    assert "POP1" in [t["name"] for t in new.scenario.to_dict()["threats"]]
    assert new.check["holds"]
    # the files: `ctp check NEW --parent PLAN` verifies the pair
    p, n = tmp_path / "plan.json", tmp_path / "new.json"
    plan.save(p)
    new.save(n)
    out = cli("check", SC1, n, "--parent", p)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "junction with the parent" in out.stdout
    # the same re-plan from the saved file
    again = ctp.replan(str(p), at=30.0, events=POP, scenario=SC1)
    assert again.replan["record"] == rec["record"]
    assert again.objective == new.objective


def test_replan_without_events_starts_from_the_remainder(plan):
    new = ctp.replan(plan, at=20.0)
    assert new.success
    assert new.replan["parent_remainder_holds"]
    assert new.replan["record"]["events"] == []


def test_a_measured_state_put_on_the_limits_is_noted(plan, tmp_path):
    # UCAV1 measured 4 m/s above v_max at 30 s: the start is put on the
    # limit, and the note is in the result and in the saved file's record
    s = plan.to_dict()["vehicles"][0]["samples"]
    i = min(range(len(s["t"])), key=lambda k: abs(s["t"][k] - 30.0))
    vmax = plan.scenario.to_dict()["limits"]["v"][1]
    ev = {"kind": "measured_state", "vehicle": "UCAV1",
          "position": [s["x"][i], s["y"][i], s["h"][i]], "speed": vmax + 4.0,
          "gamma_deg": 0.0, "heading_deg": s["psi"][i] * 180.0 / 3.141592653589793}
    new = ctp.replan(plan, at=30.0, events=[ev])
    notes = new.replan["notes"]
    assert any("UCAV1 airspeed" in n and "put on the limit" in n for n in notes), notes
    assert new.replan["record"]["notes"] == notes
    n = tmp_path / "new.json"
    new.save(n)
    assert json.loads(n.read_text())["replan"]["notes"] == notes
    assert ctp.replan(plan, at=30.0).replan["notes"] == []


def test_bad_replans_raise_the_cli_messages(plan):
    with pytest.raises(ctp.UsageError, match="event 1.*kinds: threat"):
        ctp.replan(plan, at=30.0, events=[{"kind": "meteor"}])
    with pytest.raises(ctp.UsageError, match="releases at"):
        ctp.replan(plan, at=1e4)
    with pytest.raises(ctp.UsageError, match="scenario="):
        ctp.replan(str(SC1), at=30.0)
    with pytest.raises(TypeError, match="events"):
        ctp.replan(plan, at=30.0, events="threat")
