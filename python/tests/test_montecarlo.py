"""Monte Carlo suites (the spec's `simulate` section): the closed loop over
seeds, by the `ctp suite` command and by ctp.suite.run on a Dask
LocalCluster, gives the same records and distributions apart from times."""

import json
import os
import subprocess
from pathlib import Path

import pytest

import ctp.suite

ROOT = Path(__file__).resolve().parents[2]
CLI = Path(os.environ.get("CTP_BIN", ROOT / "target" / "release" / "ctp"))


def spec_file(tmp_path):
    spec = {
        "name": "mc",
        "backends": ["sqp"],
        "settings": {"time_limit_s": 60},
        "simulate": {
            "scenarios": [{"path": str(ROOT / "scenarios" / "scenario1.json"), "name": "s1"}],
            "seeds": [1, 2],
            "disturbances": ["gust:sigma=1,L=300"],
            "replan_every_s": 40,
            "margin_m": 30,
            "collocation": 25,
            "control_points": 10,
        },
    }
    p = tmp_path / "mc.json"
    p.write_text(json.dumps(spec))
    return p


def timeless(recs):
    out = []
    for r in recs:
        r = {k: v for k, v in r.items() if k not in ("solve_time_s", "times_s")}
        r["simulation"] = {k: v for k, v in r["simulation"].items() if k != "latency_s"}
        out.append(r)
    return out


def records(out):
    return [json.loads(l) for l in (Path(out) / "results.jsonl").read_text().splitlines()]


def test_monte_carlo_on_dask_matches_the_command(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    spec = spec_file(tmp_path)
    assert CLI.exists(), f"{CLI}: build it (cargo build --release) or set CTP_BIN"
    p = subprocess.run(
        [str(CLI), "suite", str(spec), "--out", str(tmp_path / "cli"), "--jobs", "1"],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        rep = ctp.suite.run(spec, tmp_path / "dask", client=client)
    cli = records(tmp_path / "cli")
    assert timeless(records(tmp_path / "dask")) == timeless(cli)
    assert [r["case"] for r in cli] == ["sim/s1-d1-s1", "sim/s1-d1-s2"]
    assert all(r["solved"] and r["simulation"]["replans"] == 2 for r in cli)
    (g,) = rep["simulations"]
    assert (g["runs"], g["succeeded"], g["failed_solves"]) == (2, 2, 0)
    for k in ("arrival_spread_s", "min_separation_m", "miss_m", "latency_ms"):
        d = g[k]
        assert d["min"] <= d["p5"] <= d["median"] <= d["p95"] <= d["max"], k
    cli_rep = json.loads((tmp_path / "cli" / "report.json").read_text())
    for k in ("arrival_spread_s", "min_separation_m", "miss_m"):
        assert cli_rep["simulations"][0][k] == g[k]
