"""ctp.suite: the same suite run by the `ctp suite` command (serial, child
processes), by ctp.suite.run in this process, and on a Dask LocalCluster with
2 worker processes gives the same records and reports apart from times;
re-runs resume; bad specs raise the command's message."""

import json
import os
import subprocess
from pathlib import Path

import pytest

import ctp
import ctp.suite

ROOT = Path(__file__).resolve().parents[2]
CLI = Path(os.environ.get("CTP_BIN", ROOT / "target" / "release" / "ctp"))


def spec_file(tmp_path, backends):
    spec = {
        "name": "pytest",
        "backends": backends,
        "settings": {"time_limit_s": 30, "max_iter": 200},
        "generated": [
            {"name": "g", "vehicles": [1, 2], "seeds": 4, "collocation": 10, "control_points": 8}
        ],
        "scenarios": [
            {"path": str(ROOT / "scenarios" / "scenario1.json"), "collocation": 10, "control_points": 8}
        ],
    }
    p = tmp_path / "spec.json"
    p.write_text(json.dumps(spec))
    return p


def records(out):
    return [json.loads(l) for l in (Path(out) / "results.jsonl").read_text().splitlines()]


def no_times(recs):
    return [{k: v for k, v in r.items() if k not in ("solve_time_s", "times_s")} for r in recs]


def timeless_report(rep):
    """The report without the time-derived figures."""
    rep = json.loads(json.dumps(rep))
    del rep["profile_time"]
    for row in rep["backend_rows"]:
        del row["sgm_time_s"], row["sgm_time_common_s"]
    for row in rep["case_rows"]:
        for r in row["results"]:
            if r is not None:
                del r["solve_time_s"], r["times_s"]
    return rep


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("suite")
    spec = spec_file(tmp, ctp.available_solvers())
    assert CLI.exists(), f"{CLI}: build it (cargo build --release) or set CTP_BIN"
    p = subprocess.run(
        [str(CLI), "suite", str(spec), "--out", str(tmp / "cli"), "--jobs", "1"],
        capture_output=True,
        text=True,
    )
    if p.returncode == 2 and "backends[" in p.stderr:
        pytest.skip(f"the ctp binary lacks a backend of the wheel: {p.stderr.strip()}")
    assert p.returncode == 0, p.stderr
    return spec, tmp


def test_in_process_run_matches_the_command_and_resumes(suite):
    spec, tmp = suite
    out = tmp / "serial"
    rep = ctp.suite.run(spec, out)
    cli = records(tmp / "cli")
    assert len(cli) == 3 * len(ctp.available_solvers())
    assert no_times(records(out)) == no_times(cli)
    assert all(r["solved"] and r["solve_time_s"] > 0 for r in cli)
    cli_rep = json.loads((tmp / "cli" / "report.json").read_text())
    assert timeless_report(rep) == timeless_report(cli_rep)
    md = (out / "report.md").read_text()
    assert md.startswith("# Benchmark suite `pytest`")
    for f in ["profile-time.svg", "profile-iterations.svg"]:
        assert (out / f).read_text().startswith("<svg")
    # nothing left to do: a re-run leaves the file as it was, times included
    before = (out / "results.jsonl").read_text()
    assert ctp.suite.pending(spec, out) == []
    ctp.suite.run(spec, out)
    assert (out / "results.jsonl").read_text() == before
    # a lost record is redone, and only that one
    lines = before.splitlines()
    (out / "results.jsonl").write_text("\n".join(lines[1:]) + "\n")
    todo = ctp.suite.pending(spec, out)
    assert [(r["case"], r["backend"]) for r in todo] == [(cli[0]["case"], cli[0]["backend"])]
    ctp.suite.run(spec, out)
    after = (out / "results.jsonl").read_text().splitlines()
    assert after[1:] == lines[1:]
    assert no_times(records(out)) == no_times(cli)


def test_dask_local_cluster_matches_the_command(suite):
    distributed = pytest.importorskip("dask.distributed")
    spec, tmp = suite
    out = tmp / "dask"
    # Ipopt is not thread-safe: worker processes with one thread each
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        rep = ctp.suite.run(spec, out, client=client)
        # the workers are two processes other than this one
        pids = client.run(os.getpid)
        assert len(pids) == 2 and os.getpid() not in pids.values()
    cli = records(tmp / "cli")
    assert no_times(records(out)) == no_times(cli)
    cli_rep = json.loads((tmp / "cli" / "report.json").read_text())
    assert timeless_report(rep) == timeless_report(cli_rep)


def test_bad_spec_raises_the_commands_message(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps({"name": "x", "backends": ["sqp"], "generated": [{"name": "g", "vehicles": 0}]}))
    with pytest.raises(ctp.UsageError) as e:
        ctp.suite.run(p, tmp_path / "out")
    msg = str(e.value)
    assert msg.startswith(f"suite spec {p}: generated[0].vehicles: expected an integer >= 1, got 0"), msg
    if CLI.exists():
        cli = subprocess.run([str(CLI), "suite", str(p), "--out", str(tmp_path / "o")], capture_output=True, text=True)
        assert cli.returncode == 2
        assert cli.stderr.strip() == f"ctp: error: {msg}"


def test_a_failed_task_is_recorded_as_crashed(tmp_path):
    spec = tmp_path / "s.json"
    spec.write_text(json.dumps({
        "name": "one", "backends": ["sqp"],
        "generated": [{"name": "g", "vehicles": 1, "seeds": 1, "collocation": 10, "control_points": 8}],
    }))
    out = tmp_path / "out"
    [run] = ctp.suite.pending(spec, out)
    assert run["case"] == "g/n1-s1-nc10-m8" and run["backend"] == "sqp"
    line = ctp.suite._failed(json.dumps(run), "crashed", "dask task failed: KilledWorker")
    ctp.suite._append(str(out / "results.jsonl"), line)
    assert ctp.suite.pending(spec, out) == []
    rep = ctp.suite.report(spec, out)
    row = rep["backend_rows"][0]
    assert (row["solved"], row["failures"]) == (0, {"crashed": 1})
    assert "KilledWorker" in (out / "report.md").read_text()
