"""Benchmark suites: ``ctp.suite.run(spec, out, client=None)``.

The same suite as ``ctp suite SPEC --out OUT`` (spec format:
``docs/suites.md``): every (case, backend) run not yet recorded in
``OUT/results.jsonl`` is solved, its record appended as soon as it is done
(so an interrupted suite resumes), then the file is rewritten in suite order
and the reports ``OUT/report.md``, ``OUT/report.json``,
``OUT/profile-time.svg`` and ``OUT/profile-iterations.svg`` are written by
the same Rust code as the command's. Records are identical to the command's
apart from ``solve_time_s``.

Without a client the runs are solved one after the other in this process.
With a ``dask.distributed.Client`` each run is one task that calls the Rust
solve in the worker process with the GIL released. Ipopt is not
thread-safe: give the workers one thread each, e.g.
``LocalCluster(n_workers=2, threads_per_worker=1, processes=True)``.
Workers must import the same ``ctp`` wheel and read scenario files at the
same paths (generated families need no files). A task that fails (e.g. its
worker died) is recorded with status ``crashed``, as the command records a
dead child process. Dask is optional: it is
imported only when a client is given.
"""

import json
import os

__all__ = ["run", "report", "pending"]


def _task(run_json):
    """One run on a Dask worker: its record as a JSON line."""
    return _run(run_json)  # noqa: F821 (attached by the extension)


def pending(spec, out):
    """The runs of ``spec`` not yet recorded in ``out/results.jsonl`` (dicts)."""
    todo, _, _ = _plan(os.fspath(spec), os.fspath(out))  # noqa: F821
    return [json.loads(r) for r in todo]


def report(spec, out):
    """Rewrite ``out/results.jsonl`` in suite order and the reports from it
    (``ctp suite SPEC --out OUT --report-only``): records of other runs or
    settings are set aside in ``out/results-other.jsonl``, never deleted,
    and come back when their spec is reported again; returns the report dict
    (the content of ``out/report.json``)."""
    text, set_aside, unparsable = _finish(os.fspath(spec), os.fspath(out))  # noqa: F821
    rep = json.loads(text)
    if set_aside or unparsable:
        import warnings

        warnings.warn(
            f"set aside from results.jsonl: {set_aside} record(s) of other runs or settings "
            f"(kept in results-other.jsonl), {unparsable} unparsable line(s) "
            f"(kept in results-unparsable.txt)"
        )
    return rep


def run(spec, out, client=None, progress=False):
    """Run the suite ``spec`` (a spec file path) into the directory ``out``;
    returns the report dict. ``client``: a ``dask.distributed.Client`` (one
    task per run) or None (serial, in this process). ``progress``: print one
    line per finished run."""
    todo, total, results = _plan(os.fspath(spec), os.fspath(out))  # noqa: F821

    def done(k, line):
        _append(results, line)  # noqa: F821
        if progress:
            r = json.loads(line)
            print(
                f"[{k}/{len(todo)}] {r['case']} / {r['backend']}: {r['status']}, "
                f"{r['iterations']} iterations, {r['solve_time_s']:.2f} s",
                flush=True,
            )

    if progress:
        print(f"suite: {total} runs, {total - len(todo)} already in {results}, {len(todo)} to run")
    if client is None:
        for k, r in enumerate(todo, 1):
            done(k, _run(r))  # noqa: F821
    elif todo:
        from dask.distributed import as_completed

        futures = client.map(_task, todo, pure=False)
        run_of = {fut.key: r for fut, r in zip(futures, todo)}
        for k, fut in enumerate(as_completed(futures), 1):
            try:
                line = fut.result()
            except Exception as e:  # the task or its worker died: a result too
                line = _failed(run_of[fut.key], "crashed", f"dask task failed: {e!r}")  # noqa: F821
            done(k, line)
    return report(spec, out)
