"""``gfopt sweep``: specs, the result table, resuming, failures, and rows equal to the serial commands.

The clusters here are real: an embedded LocalCluster of processes, and a
``dask scheduler`` with two ``dask worker`` processes on 127.0.0.1.  The
expensive runs are module fixtures that several tests read.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gfopt.errors import GfoptError
from gfopt.sweep import KINDS, load_spec, parse_spec, read_results, run_sweep
from gfopt.sweep._store import RUN_COLUMNS
from helpers import start_sweep

ROOT = Path(__file__).resolve().parents[1]
RUN_DEPENDENT = [name for name, _ in RUN_COLUMNS]

SIMULATE_SPEC = """\
name = "sim"
task = "simulate"
[grid]
layout = ["hm2017-proposed", "hm2017-a3"]
scenario = ["tumble"]
duration = [1.0]
estimator = ["auto", "linear"]
seed = [3, 4]
"""

SEARCH_SPEC = """\
name = "srch"
task = "search"
[grid]
chips = [4]
triaxial = [true]
mount = ["corners", "faces"]
aligned = [true]
starts = [8]
seed = [1]
"""

TABLE_SPEC = """\
name = "tab"
task = "table"
[grid]
layout = ["hm2017-proposed", "hm2017-a2", "hm2017-a3"]
"""


def gfopt(*args: str, env=None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gfopt", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        **kw,
    )


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    """Subprocess environment: this checkout's gfopt, a private persistent JAX cache."""
    patch = pytest.MonkeyPatch()
    patch.setenv("GFOPT_CACHE_DIR", str(tmp_path_factory.mktemp("jax-cache")))  # workers inherit it
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    yield e
    patch.undo()


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def comparable(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=RUN_DEPENDENT).reset_index(drop=True)


# -- specs ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "text,fragment",
    [
        ('name = "x"\ntask = "table"\n[grid]\nlayout = ["a"\n', "line 4: malformed TOML"),
        (
            'name = "x"\ntask = "tabel"\n[grid]\nlayout = ["hm2017-a3"]\n',
            "line 2: task: unknown task kind 'tabel'",
        ),
        (
            'task = "simulate"\n[grid]\nlayout = ["hm2017-a3"]\nsed = [1]\n',
            "line 4: grid.sed: unknown parameter",
        ),
        ('task = "table"\n[grid]\n', "empty grid"),
        ('task = "table"\n', "missing [grid]"),
        ('task = "table"\n[grid]\nlayout = []\n', "line 3: grid.layout: empty list"),
        (
            'task = "simulate"\n[grid]\nlayout = ["hm2017-a3"]\nseed = [1.5]\n',
            "grid.seed[0]: must be an integer",
        ),
        (
            'task = "simulate"\n[grid]\nlayout = ["hm2017-a3"]\nseed = 1\n',
            "must be a list of values",
        ),
        (
            'task = "simulate"\n[grid]\nlayout = ["hm2017-a3"]\nscenario = ["spin"]\n',
            "unknown value 'spin'",
        ),
        ('task = "table"\n[grid]\nlayout = ["no-such-layout"]\n', "grid.layout[0]"),
        ('task = "table"\n[grid]\nlayout = ["missing.json"]\n', "missing.json"),
        ('task = "search"\n[grid]\nsensors = [8]\nchips = [4]\n', "exclude each other"),
        ('task = "search"\n[grid]\nseed = [1]\n', "needs 'sensors' or 'chips'"),
        (
            'task = "table"\nworkers = 3\n[grid]\nlayout = ["hm2017-a3"]\n',
            "line 2: workers: unknown key",
        ),
        ('task = "simulate"\n[grid]\nseed = [1]\n', "needs grid.layout"),
        ('task = "table"\n[grid]\nlayout = ["hm2017-a3", "hm2017-a3"]\n', "listed twice"),
        (
            'name = "../x"\ntask = "table"\n[grid]\nlayout = ["hm2017-a3"]\n',
            "line 1: name: must be a plain name",
        ),
    ],
)
def test_bad_spec_is_one_error_naming_where(tmp_path, text, fragment):
    with pytest.raises(GfoptError) as info:
        parse_spec(text, source="s.toml", base=tmp_path)
    assert fragment in str(info.value)
    assert str(info.value).startswith("s.toml")
    assert "\n" not in str(info.value)


def test_tasks_are_the_product_in_order_with_stable_keys(tmp_path):
    spec = parse_spec(SIMULATE_SPEC, base=tmp_path)
    tasks = spec.tasks()
    assert len(tasks) == 2 * 2 * 2
    # The last grid entry varies fastest; unnamed parameters take the command's defaults.
    assert [(t.params["layout"], t.params["estimator"], t.params["seed"]) for t in tasks[:3]] == [
        ("hm2017-proposed", "auto", 3),
        ("hm2017-proposed", "auto", 4),
        ("hm2017-proposed", "linear", 3),
    ]
    assert tasks[0].params["rate"] == 100.0 and tasks[0].params["edge"] is None
    assert set(tasks[0].params) == {p.name for p in KINDS["simulate"].parameters}
    keys = [t.key for t in tasks]
    assert len(set(keys)) == len(keys)
    assert keys == [t.key for t in parse_spec(SIMULATE_SPEC, base=tmp_path).tasks()]
    # The key covers the code version and every parameter, not the spec's name.
    assert keys != [t.key for t in spec.tasks(version="other")]
    renamed = parse_spec(SIMULATE_SPEC.replace('"sim"', '"other"'), base=tmp_path)
    assert [t.key for t in renamed.tasks()] == keys
    longer = parse_spec(SIMULATE_SPEC.replace("[1.0]", "[2.0]"), base=tmp_path)
    assert not set(keys) & {t.key for t in longer.tasks()}


def test_layout_files_are_read_relative_to_the_spec_and_hashed(tmp_path):
    from gfopt import catalogue
    from gfopt.interchange import write_layout

    write_layout(catalogue.load("hm2017-a3"), tmp_path / "mine.json")
    spec_path = write(tmp_path / "s.toml", 'task = "table"\n[grid]\nlayout = ["mine.json"]\n')
    first = load_spec(spec_path).tasks()[0]
    assert first.inputs["layout"].content_hash() == catalogue.load("hm2017-a3").content_hash()
    write_layout(catalogue.load("hm2017-a2"), tmp_path / "mine.json")
    assert load_spec(spec_path).tasks()[0].key != first.key


def test_cli_bad_input_exits_2_with_one_line(tmp_path, env):
    bad = write(tmp_path / "bad.toml", 'task = "table"\n[grid]\nlayout = ["hm2017-a3",\n')
    done = gfopt("sweep", str(bad), env=env)
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and f"{bad}, line 3: malformed TOML" in done.stderr
    spec = write(tmp_path / "t.toml", TABLE_SPEC)
    with socket.socket() as s:  # a port that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    done = gfopt(
        "sweep",
        str(spec),
        "--scheduler",
        f"tcp://127.0.0.1:{port}",
        "-o",
        str(tmp_path / "out"),
        env=env,
    )
    assert done.returncode == 2
    assert done.stderr == (
        f"gfopt: error: scheduler tcp://127.0.0.1:{port}: cannot reach the "
        "scheduler (Connection refused)\n"
    )


# -- the embedded cluster, through the command line ---------------------------------------
@pytest.fixture(scope="module")
def embedded(tmp_path_factory, env):
    """The simulate spec, run by ``gfopt sweep --workers 1`` (the command line, end to end)."""
    base = tmp_path_factory.mktemp("embedded")
    spec = write(base / "sim.toml", SIMULATE_SPEC)
    out = base / "out"
    done = gfopt("sweep", str(spec), "--workers", "1", "-o", str(out), env=env)
    assert done.returncode == 0, done.stderr
    return {"spec": spec, "out": out, "stdout": done.stdout, "stderr": done.stderr, "env": env}


def test_rows_provenance_and_error_rows(embedded):
    df = read_results(embedded["out"])
    assert list(df["index"]) == list(range(8))
    assert "8 tasks: 0 already done, 6 ok, 2 failed" in embedded["stdout"]
    failed = df[df.status == "error"]
    # The linear estimator refuses the coupled layout: an error row, and the sweep goes on.
    assert set(failed.layout) == {"hm2017-a3"} and set(failed.estimator) == {"linear"}
    assert all(len(m.splitlines()) == 1 and "linear" in m for m in failed.error)
    assert failed.w_x_rms.isna().all()
    ok = df[df.status == "ok"]
    assert ok.error.isna().all() and (ok.samples == 101).all() and ok.w_x_rms.notna().all()
    prov = json.loads((embedded["out"] / "provenance.json").read_text())
    run = prov["runs"][-1]
    assert prov["kind"] == "simulate" and prov["spec"]["grid"]["seed"] == [3, 4]
    assert run["status"] == "complete" and run["seeds"] == [3, 4] and run["ok"] == 6
    assert run["command"][1:3] == ["sweep", str(embedded["spec"])]
    assert run["packages"]["distributed"] and run["packages"]["jax"]
    assert len(run["git"]["commit"]) == 40 and isinstance(run["git"]["dirty"], bool)
    assert run["wall_seconds"] > 0 and run["workers"] == 1
    assert not list(embedded["out"].glob(".*.tmp"))


def test_rows_equal_the_serial_simulate_command(embedded, tmp_path):
    df = read_results(embedded["out"])
    env = embedded["env"]
    for index in (0, 5):  # a decoupled layout (linear estimator) and a coupled one (recursive)
        row = df.iloc[index]
        run_csv = tmp_path / f"run{index}.csv"
        done = gfopt(
            "simulate",
            row.layout,
            "--scenario",
            "tumble",
            "--duration",
            "1",
            "--seed",
            str(row.seed),
            "--estimator",
            row.estimator,
            "-o",
            str(run_csv),
            "--json",
            env=env,
        )
        assert done.returncode == 0, done.stderr
        serial = json.loads(done.stdout)
        assert serial["estimator"] == row.estimator_used and serial["diverged"] == row.diverged
        for stat in ("rms", "max"):
            for q in ("wdot", "w", "p"):
                assert serial[stat][q] == [row[f"{q}_{a}_{stat}"] for a in "xyz"]  # exactly
        # The error statistics recomputed from the serial command's run file.
        run = pd.read_csv(run_csv)
        for q in ("wdot", "w", "p"):
            for a in "xyz":
                err = run[f"{q}_{a}_est"].to_numpy() - run[f"{q}_{a}_true"].to_numpy()
                assert row[f"{q}_{a}_rms"] == pytest.approx(
                    np.sqrt(np.mean(err**2)), rel=1e-7, abs=1e-12
                )
                assert row[f"{q}_{a}_max"] == pytest.approx(
                    np.max(np.abs(err)), rel=1e-7, abs=1e-12
                )


def test_one_worker_compiles_each_shape_once(embedded):
    df = read_results(embedded["out"])
    ok = df[df.status == "ok"]
    for _, group in ok.groupby(["layout", "estimator_used"]):
        # Tasks run in submission order on the one worker: only the first of a shape compiles.
        assert (group.jax_compiles.iloc[1:] == 0).all(), group.jax_compiles.tolist()


def test_rerun_skips_done_tasks_and_retries_error_rows(embedded):
    before = read_results(embedded["out"])
    report = run_sweep(load_spec(embedded["spec"]), embedded["out"], workers=1)
    assert (report.total, report.skipped, report.ok, report.errors) == (8, 6, 0, 2)
    after = read_results(embedded["out"])
    ok = before.status == "ok"
    pd.testing.assert_frame_equal(after[ok], before[ok])  # not recomputed (same seconds)
    assert len(json.loads((embedded["out"] / "provenance.json").read_text())["runs"]) == 2


# -- a real dask scheduler and two dask workers -------------------------------------------
@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory, env):
    base = tmp_path_factory.mktemp("dask")
    sched_file = base / "scheduler.json"
    dask = [sys.executable, "-m", "dask"]
    procs = [
        subprocess.Popen(
            [
                *dask,
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--dashboard-address",
                "127.0.0.1:0",
                "--scheduler-file",
                str(sched_file),
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        *dask,
                        "worker",
                        address,
                        "--host",
                        "127.0.0.1",
                        "--nthreads",
                        "1",
                        "--dashboard-address",
                        "127.0.0.1:0",
                        "--memory-limit",
                        "2GiB",
                    ],
                    env=env,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        import distributed

        with distributed.Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=120)
        yield address
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT if p is not procs[0] else signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_external_cluster_rows_equal_the_local_run(embedded, dask_cluster, tmp_path):
    report = run_sweep(load_spec(embedded["spec"]), tmp_path / "ext", scheduler=dask_cluster)
    assert report.workers == 2 and report.ok == 6 and report.errors == 2
    local, remote = read_results(embedded["out"]), read_results(tmp_path / "ext")
    pd.testing.assert_frame_equal(comparable(remote), comparable(local))
    assert remote.worker.nunique() == 2
    # Fresh worker processes load what the embedded run compiled from the persistent cache.
    assert remote.jax_cache_hits.sum() > 0


def test_search_and_table_rows_on_two_workers_equal_the_serial_commands(
    dask_cluster, tmp_path, env
):
    search_spec = parse_spec(SEARCH_SPEC, base=tmp_path)
    table_spec = parse_spec(TABLE_SPEC, base=tmp_path)
    run_sweep(search_spec, tmp_path / "s2", scheduler=dask_cluster)
    run_sweep(table_spec, tmp_path / "t2", scheduler=dask_cluster, table_format="csv")
    s2, t2 = read_results(tmp_path / "s2"), read_results(tmp_path / "t2")
    assert (s2.status == "ok").all() and (t2.status == "ok").all()
    assert (tmp_path / "t2" / "results.csv").exists()
    # The serial command gives the same layout, byte for byte.
    row = s2.iloc[0]  # corners, seed 1
    out = tmp_path / "serial.json"
    done = gfopt(
        "search",
        "--chips",
        "4",
        "--triaxial",
        "--mount",
        row["mount"],
        "--aligned",
        "--starts",
        "8",
        "--seed",
        str(row.seed),
        "-o",
        str(out),
        "--quiet",
        env=env,
    )
    assert done.returncode == 0, done.stderr
    assert out.read_text() == row.layout_json
    assert f"{row.gdop:.7f}" in done.stdout
    corners = s2[s2["mount"] == "corners"]
    assert corners.gdop.to_numpy() == pytest.approx(np.sqrt(9 / 8), abs=1e-12)  # proved optimum
    done = gfopt("show", "hm2017-a2", "--json", env=env)
    shown = json.loads(done.stdout)
    t_row = t2[t2.layout == "hm2017-a2"].iloc[0]
    for key in (
        "kappa",
        "gdop",
        "gdop_angular",
        "gdop_linear",
        "gdop_bound",
        "gdop_gap",
        "hash",
        "coupling",
        "n_sensors",
    ):
        assert t_row[key] == shown[key], key
    assert t_row.decoupled_angular == shown["decoupled"]["angular"]


def _cores_and_xla_threads() -> tuple[list[int], int]:
    import jax

    jax.numpy.ones(64).sum().block_until_ready()  # XLA's CPU client and its thread pools
    names = []
    for tid in os.listdir("/proc/self/task"):
        with contextlib.suppress(OSError):
            names.append(Path(f"/proc/self/task/{tid}/comm").read_text().strip())
    return sorted(os.sched_getaffinity(0)), names.count("tf_XLAEigen")


def test_embedded_workers_run_on_a_core_each():
    """XLA sizes its CPU pools by the cores a process may use: pinned, a worker runs one
    XLA thread (XLA_FLAGS alone left two beside the task thread)."""
    from gfopt.sweep._cluster import available_cores, connect

    n = min(2, available_cores())
    with connect(workers=n) as client:
        seen = client.run(_cores_and_xla_threads)
    cores = [c for c, _ in seen.values()]
    assert all(len(c) == 1 for c in cores) and len({c[0] for c in cores}) == n
    assert [threads for _, threads in seen.values()] == [1] * n


def _sleep_then_say_where(seconds: float) -> str:
    from gfopt.sweep._worker import worker_name

    time.sleep(seconds)
    return worker_name()


def test_embedded_workers_do_not_steal_tasks_placed_on_another():
    """A task placed on its shape's worker stays there while that worker lives: moved, it
    would first load its shape's kernels (Dask's work stealing does not know that)."""
    from gfopt.sweep._cluster import connect

    with connect(workers=2) as client:
        busy = sorted(client.scheduler_info()["workers"])[1]
        futures = [
            client.submit(
                _sleep_then_say_where, 0.4, workers=[busy], allow_other_workers=True, pure=False
            )
            for _ in range(10)
        ]
        where = client.gather(futures)
    assert where == [busy] * 10


_WRITER_LOADED_BEFORE_THE_CLUSTER = """
import sys
import gfopt.sweep._engine as engine
from gfopt.sweep import parse_spec

class Stop(Exception):
    pass

def connect(**_kw):
    print("pandas" in sys.modules, "pyarrow.parquet" in sys.modules)
    raise Stop

engine.connect = connect
spec = 'name = "w"\\ntask = "search"\\n[grid]\\nsensors = [9]\\nstarts = [8]\\nseed = [1]\\n'
try:
    engine.run_sweep(parse_spec(spec), sys.argv[1])
except Stop:
    pass
"""


def test_the_table_writer_is_loaded_before_the_workers_start(tmp_path, env):
    """Its first use imports pyarrow and pandas (over a second of one core); mid-sweep that
    would be taken from a worker."""
    done = subprocess.run(
        [sys.executable, "-c", _WRITER_LOADED_BEFORE_THE_CLUSTER, str(tmp_path / "out")],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["True", "True"]


# -- worker death and Ctrl-C --------------------------------------------------------------
def die_once(marker: str) -> int:
    """Kill the worker process the first time (no marker yet), then return its pid."""
    path = Path(marker)
    if not path.exists():
        path.write_text("died")
        os._exit(1)
    return os.getpid()


def die_always() -> None:
    os._exit(1)


def test_a_task_whose_worker_dies_is_retried_then_given_up(tmp_path):
    from gfopt.sweep._cluster import connect
    from gfopt.sweep._engine import _dask_outcomes

    with connect(workers=1, allowed_failures=1) as client:
        futures = [
            client.submit(die_once, str(tmp_path / "marker"), pure=False),
            client.submit(die_always, pure=False),
        ]
        outcomes = sorted(_dask_outcomes(client, futures))
    (_, once_ok, pid), (_, always_ok, message) = outcomes
    assert once_ok and pid != os.getpid() and (tmp_path / "marker").exists()
    assert not always_ok and "died 2 times" in message and "given up" in message


def _worker_threads_env() -> dict[str, str | None]:
    import jax

    jax.numpy.zeros(1).block_until_ready()  # XLA started with the flags it was given
    return {k: os.environ.get(k) for k in ("XLA_FLAGS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}


def test_embedded_workers_run_xla_and_blas_on_one_thread(monkeypatch):
    from gfopt.sweep._cluster import WORKER_ENV, connect

    for name in WORKER_ENV:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")  # the user's setting is kept
    with connect(workers=1) as client:
        (seen,) = client.run(_worker_threads_env).values()
    assert seen["XLA_FLAGS"] == WORKER_ENV["XLA_FLAGS"]
    assert "intra_op_parallelism_threads=1" in seen["XLA_FLAGS"]
    assert seen["OPENBLAS_NUM_THREADS"] == "1" and seen["OMP_NUM_THREADS"] == "3"


def test_ctrl_c_leaves_a_consistent_table(tmp_path, env):
    import psutil

    # 25 minutes of data per task (about 2 s of work each): the sweep is still running when
    # the first rows are on disk.
    spec = write(tmp_path / "slow.toml", SIMULATE_SPEC.replace("[1.0]", "[1500.0]"))
    out = tmp_path / "out"
    proc = start_sweep(spec, out, env)
    children = []
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        children = psutil.Process(proc.pid).children(recursive=True) or children
        if (out / "results.parquet").exists() and len(read_results(out)) >= 1:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C in a terminal: the whole process group
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    # No worker tracebacks: the workers ignore the signal and are closed by the client.
    assert "Traceback" not in stderr, stderr
    assert "interrupted" in stderr.splitlines()[-1] and "resume" in stderr, stderr
    rows = read_results(out)
    assert 1 <= len(rows) < 8
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["runs"][-1]["status"] == "interrupted"
    assert not list(out.glob(".*.tmp"))
    assert children
    psutil.wait_procs(children, timeout=15)  # the nannies may take a moment to reap
    assert not [c for c in children if c.is_running() and c.status() != psutil.STATUS_ZOMBIE]


# -- the studies' Monte Carlo through the engine -------------------------------------------
def load_study(name: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        f"study_{name}", ROOT / "studies" / name / "run.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_study_monte_carlo_on_the_cluster_equals_the_serial_one(dask_cluster):
    from gfopt import catalogue
    from gfopt.simulate import (
        SensorModel,
        augmented_observability,
        layout_in_metres,
        layout_matrices,
    )
    from gfopt.sweep import Engine

    s5, gve, mt = (
        load_study("section5"),
        load_study("gdop_vs_error"),
        load_study("mounting_tolerance"),
    )
    proposed = layout_in_metres(catalogue.load("hm2017-proposed"), 0.05)
    a2 = layout_in_metres(catalogue.load("hm2017-a2"), 0.05)
    bias = s5.table1_bias_per_element(proposed)
    S_nom = layout_matrices(proposed)[2]
    model = SensorModel.adxl345()
    batches = [
        (s5.end_errors, [(proposed, 1, bias)]),
        (gve.seed_errors, [(a2, 0, 1.0, model, augmented_observability(a2)[0])]),
        (mt.level_draws, [(proposed, "angle", 2.0, 3, S_nom)]),
        (mt.simulation_check, [(proposed, 1, S_nom)]),
    ]
    with Engine(scheduler=dask_cluster) as engine:
        for fn, calls in batches:
            np.testing.assert_equal(engine.map(fn, calls), [fn(*c) for c in calls])
    assert Engine().map(len, [("ab",), ("c",)]) == [2, 1]  # no cluster: here, in order


def test_calibrate_rows_equal_the_serial_command(dask_cluster, tmp_path, env):
    from gfopt import catalogue
    from gfopt.calibrate import write_recording
    from gfopt.simulate import SensorModel, layout_in_metres, simulate

    nominal = layout_in_metres(catalogue.load("hm2017-proposed"))
    run = simulate(
        nominal, "calibration", None, 100.0, 1, sensor_model=SensorModel.from_options(bias_mg=2.0)
    )
    write_recording(run, tmp_path / "rec.csv")
    spec = parse_spec(
        'task = "calibrate"\n[grid]\nlayout = ["hm2017-proposed"]\nrecording = ["rec.csv"]\n',
        base=tmp_path,
    )  # relative to the spec
    run_sweep(spec, tmp_path / "out", scheduler=dask_cluster)
    row = read_results(tmp_path / "out").iloc[0]
    assert row.status == "ok", row.error
    # Dask starts workers with single-threaded BLAS (distributed.nanny.pre-spawn-environ);
    # the fit's sums then run in one order, so the serial command is run the same way.
    one_thread = dict(env, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    done = gfopt(
        "calibrate",
        "hm2017-proposed",
        str(tmp_path / "rec.csv"),
        "-o",
        str(tmp_path / "cal.json"),
        env=one_thread,
    )
    assert done.returncode == 0, done.stderr
    serial, swept = (
        json.loads((tmp_path / "cal.json").read_text()),
        json.loads(row.calibration_json),
    )
    for key in ("fit", "elements", "parameters", "estimate", "covariance", "undetermined"):
        assert swept[key] == serial[key], key
    assert (
        row.converged and row.chi2 == serial["fit"]["chi2"] and row.spins == serial["fit"]["spins"]
    )
