"""``gfopt sweep``: one row per task of the current spec in grid order, options checked before
any cluster starts, failures that say so, the task timeout, --dry-run, killed runs.

The clusters here are real (embedded LocalClusters of processes).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gfopt.sweep import parse_spec, plan_sweep, read_results, run_status, run_sweep
from gfopt.sweep._store import ResultTable
from helpers import start_sweep

ROOT = Path(__file__).resolve().parents[1]

TABLE = """\
name = "tab"
task = "table"
[grid]
layout = {layouts}
"""
LAYOUTS = ["hm2017-proposed", "hm2017-a2", "hm2017-a3"]


def gfopt(*args, env=None, timeout=300, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gfopt", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
        **kw,
    )


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    e = dict(os.environ)
    e["GFOPT_CACHE_DIR"] = str(tmp_path_factory.mktemp("jax-cache"))
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    return e


def table_spec(layouts):
    return parse_spec(TABLE.format(layouts=json.dumps(layouts)))


# -- checked before anything starts --------------------------------------------------------
@pytest.mark.parametrize(
    "grid,message",
    [
        (
            'task = "simulate"\n[grid]\nlayout = ["hm2017-proposed"]\nduration = [1.0, -5.0]',
            "task 1 (layout = 'hm2017-proposed', duration = -5.0): duration: must be positive, got -5.0",
        ),
        (
            'task = "simulate"\n[grid]\nlayout = ["hm2017-proposed"]\nduration = [0.001]',
            "fewer than 2 samples",
        ),
        (
            'task = "simulate"\n[grid]\nlayout = ["hm2017-proposed"]\nrate = [0.0]',
            "rate: must be positive, got 0.0",
        ),
        ('task = "simulate"\n[grid]\nlayout = ["hm2017-proposed"]\nbias_mg = [-1.0]', "task 0"),
        (
            'task = "search"\n[grid]\nsensors = [12, 2]',
            "task 1 (sensors = 2): --sensors: 2 sensors given; at least 6 are needed",
        ),
        ('task = "search"\n[grid]\nsensors = [12]\nstarts = [0]', "--starts: must be at least 1"),
        ('task = "search"\n[grid]\nsensors = [12]\ntime_limit = [-1.0]', "--time-limit"),
        (
            'task = "calibrate"\n[grid]\nlayout = ["hm2017-proposed"]\nrecording = ["r.csv"]\n'
            "edge = [-0.05]",
            "edge: must be positive",
        ),
    ],
)
def test_out_of_range_options_fail_before_any_cluster(tmp_path, env, grid, message):
    (tmp_path / "r.csv").write_text("t\n")
    spec = tmp_path / "s.toml"
    spec.write_text(f'name = "bad"\n{grid}\n')
    out = tmp_path / "out"
    done = gfopt("sweep", spec, "-o", out, "--workers", "1", env=env, timeout=120)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert f"{spec}: task" in done.stderr
    assert not out.exists()  # nothing started, nothing written
    dry = gfopt("sweep", spec, "-o", out, "--dry-run", env=env, timeout=120)
    assert dry.returncode == 2 and message in dry.stderr


def test_dry_run_says_what_would_run_and_writes_nothing(tmp_path, env):
    spec = tmp_path / "tab.toml"
    spec.write_text(TABLE.format(layouts=json.dumps(LAYOUTS)))
    out = tmp_path / "out"
    done = gfopt("sweep", spec, "-o", out, "--dry-run", env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[0].startswith("tab: 3 table tasks: 0 done, 3 to run; 0 rows")
    assert "task 2: layout = 'hm2017-a3'" in done.stdout
    assert not out.exists()
    plan = plan_sweep(table_spec(LAYOUTS), out)
    assert (plan.total, plan.done, [t.index for t in plan.todo]) == (3, 0, [0, 1, 2])


# -- keys --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kind,param,extra",
    [
        ("calibrate", "recording", 'layout = ["hm2017-proposed"]\n'),
        ("simulate", "trajectory", 'layout = ["hm2017-proposed"]\nscenario = ["csv"]\n'),
    ],
)
def test_a_task_key_follows_the_content_of_the_file_it_reads(tmp_path, kind, param, extra):
    data = tmp_path / "data.csv"
    text = f'name = "k"\ntask = "{kind}"\n[grid]\n{extra}{param} = ["data.csv"]\n'
    data.write_text("t,a\n0,1\n")
    first = parse_spec(text, base=tmp_path).tasks("v")[0].key
    assert parse_spec(text, base=tmp_path).tasks("v")[0].key == first
    data.write_text("t,a\n0,2\n")  # same name, other content
    assert parse_spec(text, base=tmp_path).tasks("v")[0].key != first


# -- the table -----------------------------------------------------------------------------
def fake_row(task, **kw):
    from gfopt.sweep import KINDS

    kind = KINDS[task.kind]
    row = {"index": task.index, "key": task.key, "status": "ok", "error": None, **task.params}
    row.update({c.name: None for c in kind.results})
    row.update(seconds=0.0, worker="w", jax_compiles=0, jax_cache_hits=0, code_version="v")
    row.update(kw)
    return row


@pytest.mark.parametrize("fmt", ["parquet", "csv"])
def test_the_table_is_written_in_grid_order(tmp_path, fmt):
    spec = table_spec(LAYOUTS)
    tasks = spec.tasks("v")
    table = ResultTable(tmp_path, spec.task_kind, fmt)
    for i in (1, 2, 0):  # neither the grid's order nor its reverse
        table.add(fake_row(tasks[i]))
    table.flush()
    if fmt == "parquet":
        import pyarrow.parquet as pq

        on_disk = pq.read_table(tmp_path / "results.parquet").column("index").to_pylist()
    else:
        import csv

        with open(tmp_path / "results.csv") as fh:
            on_disk = [int(r["index"]) for r in csv.DictReader(fh)]
    assert on_disk == [0, 1, 2]


def test_rows_of_other_code_or_specs_move_to_superseded(tmp_path):
    old = table_spec(LAYOUTS)
    table = ResultTable(tmp_path, old.task_kind)
    for task in old.tasks("old-code"):
        table.add(fake_row(task))
    for task in old.tasks("new-code")[:2]:
        table.add(fake_row(task))
    table.flush()
    # the new spec reorders the grid and runs the new code
    new = table_spec(list(reversed(LAYOUTS)))
    tasks = new.tasks("new-code")
    table = ResultTable(tmp_path, new.task_kind)
    assert table.prune(tasks) == 3
    table.flush()
    rows = read_results(tmp_path)
    assert list(rows["index"]) == [1, 2]  # hm2017-a2, hm2017-proposed: kept, re-indexed
    assert list(rows["layout"]) == ["hm2017-a2", "hm2017-proposed"]
    assert set(rows["key"]) == {t.key for t in tasks[1:]}
    assert rows["index"].is_unique
    import pyarrow.parquet as pq

    other = pq.read_table(tmp_path / "superseded.parquet").to_pylist()
    assert {r["key"] for r in other} == {t.key for t in old.tasks("old-code")}


def test_reordered_grid_and_code_change_keep_one_row_per_task(tmp_path, env):
    """On a real cluster: a rerun with the grid reordered recomputes nothing and keeps one row
    per task in the new order; rows of another code version go to superseded."""
    out = tmp_path / "out"
    first = run_sweep(table_spec(LAYOUTS), out, workers=1)
    assert (first.ok, first.errors, first.superseded) == (3, 0, 0)
    # a row of other code, as an older gfopt left it
    table = ResultTable(out, table_spec(LAYOUTS).task_kind)
    stale = table_spec(LAYOUTS).tasks("older-code")[0]
    table.add(fake_row(stale, index=0))
    table.flush()
    assert len(read_results(out)) == 4
    again = run_sweep(table_spec(list(reversed(LAYOUTS))), out, workers=1)
    assert (again.skipped, again.ok, again.superseded) == (3, 0, 1)
    rows = read_results(out)
    assert list(rows["index"]) == [0, 1, 2]
    assert list(rows["layout"]) == list(reversed(LAYOUTS))
    assert (out / "superseded.parquet").exists()
    assert run_status(out) == ["complete", "complete"]


# -- failures --------------------------------------------------------------------------------
def test_every_task_failing_exits_1(tmp_path, env):
    (tmp_path / "r.csv").write_text("not a recording\n")
    spec = tmp_path / "cal.toml"
    spec.write_text(
        'name = "cal"\ntask = "calibrate"\n[grid]\nlayout = ["hm2017-proposed"]\n'
        'recording = ["r.csv"]\n'
    )
    out = tmp_path / "out"
    done = gfopt("sweep", spec, "-o", out, "--workers", "1", "-q", env=env)
    assert done.returncode == 1, done.stderr
    assert "1 failed" in done.stdout
    assert done.stderr.strip().startswith("gfopt: every task failed; first error:")
    assert list(read_results(out)["status"]) == ["error"]


def test_a_task_past_its_timeout_gets_an_error_row(tmp_path):
    spec = parse_spec(
        'name = "t"\ntask = "simulate"\n[grid]\nlayout = ["hm2017-proposed"]\n'
        'scenario = ["tumble"]\nduration = [0.5, 100000.0]\n'
    )
    t0 = time.perf_counter()
    report = run_sweep(spec, tmp_path / "out", workers=1, task_timeout=20.0)
    assert time.perf_counter() - t0 < 150
    rows = read_results(tmp_path / "out")
    assert list(rows["status"]) == ["ok", "error"], rows.error.tolist()
    assert rows["error"][1].startswith("timed out after 20 s (task timeout)")
    assert (report.ok, report.errors) == (1, 1)


def test_a_killed_sweep_is_marked_interrupted(tmp_path, env):
    spec = tmp_path / "slow.toml"
    spec.write_text(
        'name = "slow"\ntask = "simulate"\n[grid]\nlayout = ["hm2017-proposed"]\n'
        'scenario = ["tumble"]\nduration = [0.5, 100000.0]\n'
    )
    out = tmp_path / "out"
    proc = start_sweep(spec, out, env)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "results.parquet").exists() and len(read_results(out)) >= 1:
            break
        time.sleep(0.2)
    assert run_status(out) == ["running"]
    os.killpg(proc.pid, signal.SIGKILL)  # nothing can be written on the way out
    proc.communicate(timeout=60)
    assert json.loads((out / "provenance.json").read_text())["runs"][-1]["status"] == "running"
    assert run_status(out) == ["interrupted"]
    # SIGTERM: written on the way out, as after Ctrl-C
    proc = start_sweep(spec, out, env)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if len(run_status(out)) == 2:
            break
        time.sleep(0.2)
    time.sleep(2)
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    runs = json.loads((out / "provenance.json").read_text())["runs"]
    assert [r["status"] for r in runs] == ["interrupted", "interrupted"]
