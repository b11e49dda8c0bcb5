"""The evaluation budget from Python: `max_evals` of `ctp.solve` and
`ctp.replan`, as the CLI's `--max-evals KIND=N,...` (docs/python.md), against
the `ctp` command (CTP_BIN or target/release/ctp)."""

import json
import os
import subprocess
from pathlib import Path

import pytest

import ctp

ROOT = Path(__file__).resolve().parents[2]
SC1 = ROOT / "scenarios" / "scenario1.json"
CLI = Path(os.environ.get("CTP_BIN", ROOT / "target" / "release" / "ctp"))
POP = {"kind": "threat", "name": "POP1", "center": [13700, 19500, 0], "radius": 6500}


def jacobians(res):
    # evaluations: objective, gradient, constraints, jacobian, hessian
    return sum(s["evaluations"][3] for s in res.stages)


def test_a_budget_stops_the_run_as_the_command_does(tmp_path):
    res = ctp.solve(SC1, max_evals={"jacobian": 30})
    assert res.status == "evaluation_limit"
    assert not res.success
    assert 0 < jacobians(res) <= 30
    # the text form is the same budget
    again = ctp.solve(SC1, max_evals="jacobian=30")
    assert again.iterations == res.iterations
    assert again.objective == res.objective
    out = tmp_path / "cli.json"
    p = subprocess.run(
        [str(CLI), "solve", str(SC1), "--quiet", "--max-evals", "jacobian=30", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 1, p.stderr
    sol = json.loads(out.read_text())
    assert sol["status"] == res.status
    assert [s["iterations"] for s in sol["stages"]] == [s["iterations"] for s in res.stages]


def test_an_ample_budget_changes_nothing(result1):
    res = ctp.solve(SC1, max_evals={"objective": 10**6, "hessian": 10**6})
    assert res.success
    assert res.iterations == result1.iterations
    assert res.objective == result1.objective


def test_a_replan_under_a_budget_says_so(result1):
    new = ctp.replan(result1, at=30.0, events=[POP], max_evals="jacobian=3")
    assert new.status == "evaluation_limit"
    assert jacobians(new) <= 3


def test_bad_budgets_raise_the_commands_messages():
    with pytest.raises(ctp.UsageError, match="unknown evaluation kind `hessians`"):
        ctp.solve(SC1, max_evals={"hessians": 3})
    with pytest.raises(ctp.UsageError, match="positive integer"):
        ctp.solve(SC1, max_evals="jacobian=0")
    with pytest.raises(ctp.UsageError, match="empty evaluation budget"):
        ctp.solve(SC1, max_evals={})
    with pytest.raises(TypeError, match="positive integer"):
        ctp.solve(SC1, max_evals={"jacobian": 2.5})
    with pytest.raises(TypeError, match="dict or a str"):
        ctp.solve(SC1, max_evals=30)
