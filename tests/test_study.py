"""`gfopt study`: atomic runs into results/, provenance, and the staleness check."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gfopt import study as lib
from helpers import run_cli

ROOT = Path(__file__).resolve().parents[1]

TOY = '''"""A toy study: sums the numbers of data.txt."""
import argparse
from pathlib import Path

from gfopt._atomic import write_text_atomic
from gfopt.study import provenance
{extra}


def _helper():
    # a script loaded by path, as studies/paper loads studies/section5/run.py
    import importlib.util

    spec = importlib.util.spec_from_file_location("toy_helper", "studies/toy/helper.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=Path("results/toy"))
    args = parser.parse_args(argv)
    record = provenance.start(argv)
    numbers = [float(x) for x in Path("studies/toy/data.txt").read_text().split()]
    names = sorted(p.name for p in Path("studies/toy/inputs").iterdir())
    with open("studies/toy/blob.bin", "rb") as fh:
        numbers.append(float(len(fh.read())))
    numbers.append(_helper().OFFSET)
    {fail}
    write_text_atomic(args.out / "sum.txt", f"{{sum(numbers)}} {{len(names)}}\\n")
    record.write(args.out, seeds=[3, 4])
'''


def make_repo(tmp_path: Path, *, extra: str = "", fail: str = "pass") -> Path:
    folder = tmp_path / "studies" / "toy"
    (folder / "inputs").mkdir(parents=True)
    (folder / "inputs" / "a.txt").write_text("a\n")
    (folder / "data.txt").write_text("1 2 3\n")
    (folder / "blob.bin").write_bytes(b"\x00\x01")  # two bytes: adds 2 to the sum
    (folder / "helper.py").write_text("OFFSET = -2.0\n")
    (folder / "run.py").write_text(TOY.format(extra=extra, fail=fail))
    write_lock(tmp_path)
    return tmp_path


def write_lock(repo: Path, **versions: str) -> None:
    """A lock file pinning numpy and pyarrow as installed (or as `versions` say)."""
    from importlib import metadata

    pins = {"numpy": metadata.version("numpy"), "pyarrow": metadata.version("pyarrow")}
    pins.update(versions)
    text = "# a lock\n" + "".join(f"{k}=={v} \\\n    --hash=sha256:00\n" for k, v in pins.items())
    (repo / "requirements.lock").write_text(text)


def study(repo: Path, *args: str):
    return run_cli("study", *args, cwd=repo)


def states(repo: Path) -> dict[str, tuple[str, tuple[str, ...]]]:
    return {s.name: (s.state, s.changes) for s in lib.check(repo)}


def test_study_runs_into_results_with_provenance(tmp_path):
    repo = make_repo(tmp_path)
    done = study(repo, "toy")
    assert done.returncode == 0, done.stderr
    assert (repo / "results" / "toy" / "sum.txt").read_text() == "6.0 1\n"
    prov = json.loads((repo / "results" / "toy" / "provenance.json").read_text())
    assert prov["format"] == "gfopt-provenance"
    assert prov["study"] == "toy"
    assert prov["command"] == "gfopt study toy"
    assert prov["seeds"] == [3, 4]
    assert prov["gfopt_version"]
    assert "numpy" in prov["packages"]
    assert prov["wall_s"] >= 0
    assert set(prov["git"]) == {"commit", "dirty", "dirty_paths"}
    # code: the script and the gfopt modules it imported (not the CLI); inputs: what it read
    assert "studies/toy/run.py" in prov["code"]
    assert "studies/toy/helper.py" in prov["code"]  # loaded by path
    assert "gfopt/_atomic.py" in prov["code"]
    assert not any(k.startswith("gfopt/cli") for k in prov["code"])
    # a binary read counts as a text read does
    assert set(prov["inputs"]) == {
        "studies/toy/data.txt",
        "studies/toy/blob.bin",
        "studies/toy/inputs/",
    }
    assert prov["lock"]["file"] == "requirements.lock"
    assert prov["packages"]["numpy"] and prov["packages"]["pyarrow"]
    assert set(prov["outputs"]) == {"sum.txt"}
    # nothing left beside the result folder
    assert sorted(p.name for p in (repo / "results").iterdir()) == ["toy"]
    assert study(repo, "--check").returncode == 0
    # a result folder without provenance fails the check
    (repo / "results" / "bench").mkdir()
    (repo / "results" / "bench" / "bench.json").write_text("{}\n")
    done = study(repo, "--check")
    assert done.returncode == 1
    assert (
        "bench                  no provenance: no provenance.json: nothing says what made "
        "these files"
    ) in done.stdout.splitlines()


def test_check_finds_changed_inputs_code_and_outputs(tmp_path):
    repo = make_repo(tmp_path)
    lib.run_study("toy", repo)
    assert states(repo) == {"toy": ("current", ())}

    script = repo / "studies" / "toy" / "run.py"
    script.write_text(script.read_text().replace("import argparse", "import argparse  # note\n\n"))
    assert states(repo)["toy"][0] == "current"  # comments and blank lines do not count

    script.write_text(script.read_text().replace("sum(numbers)", "sum(numbers) + 0"))
    assert states(repo)["toy"] == ("stale", ("code studies/toy/run.py changed",))

    lib.run_study("toy", repo)
    assert states(repo)["toy"][0] == "current"
    (repo / "studies" / "toy" / "data.txt").write_text("1 2 4\n")
    (repo / "studies" / "toy" / "inputs" / "b.txt").write_text("b\n")
    assert states(repo)["toy"] == (
        "stale",
        ("input studies/toy/data.txt changed", "input studies/toy/inputs/ changed"),
    )

    lib.run_study("toy", repo)
    (repo / "results" / "toy" / "sum.txt").write_text("7\n")
    assert states(repo)["toy"] == ("stale", ("output sum.txt was changed by hand",))
    done = study(repo, "--check")
    assert done.returncode == 1
    assert "toy" in done.stdout and "output sum.txt was changed by hand" in done.stdout


def test_failed_study_leaves_old_results(tmp_path):
    repo = make_repo(tmp_path)
    lib.run_study("toy", repo)
    before = (repo / "results" / "toy" / "provenance.json").read_text()
    script = repo / "studies" / "toy" / "run.py"
    script.write_text(TOY.format(extra="", fail="raise RuntimeError('broken')"))
    with pytest.raises(RuntimeError, match="broken"):
        lib.run_study("toy", repo)
    assert (repo / "results" / "toy" / "provenance.json").read_text() == before
    assert sorted(p.name for p in (repo / "results").iterdir()) == ["toy"]


def test_list_all_requires_and_missing(tmp_path):
    repo = make_repo(tmp_path)
    other = repo / "studies" / "after"
    other.mkdir()
    # REQUIRES puts toy first; a study without provenance lines gets one from the runner
    other.joinpath("run.py").write_text(
        '"""Reads the toy result."""\nREQUIRES = ("toy",)\nimport argparse\nfrom pathlib import Path\n'
        "def main(argv=None):\n    p = argparse.ArgumentParser()\n    p.add_argument('--out', type=Path)\n"
        "    a = p.parse_args(argv)\n    a.out.mkdir(parents=True, exist_ok=True)\n"
        "    (a.out / 'copy.txt').write_text(Path('results/toy/sum.txt').read_text())\n"
    )
    assert lib.study_order(repo) == ["toy", "after"]
    assert states(repo) == {
        "after": ("missing", ("no results",)),
        "toy": ("missing", ("no results",)),
    }
    listed = study(repo, "--list")
    assert listed.returncode == 0
    assert "after" in listed.stdout and "missing" in listed.stdout and "toy study" in listed.stdout
    lib.run_all(repo)
    assert (repo / "results" / "after" / "copy.txt").read_text() == "6.0 1\n"
    prov = json.loads((repo / "results" / "after" / "provenance.json").read_text())
    assert prov["seeds"] is None and "results/toy/sum.txt" in prov["inputs"]
    assert {s.state for s in lib.check(repo)} == {"current"}
    # the toy rerun with other data makes the dependent result stale
    (repo / "studies" / "toy" / "data.txt").write_text("5\n")
    lib.run_study("toy", repo)
    assert states(repo)["after"] == ("stale", ("input results/toy/sum.txt changed",))
    # a result folder no study makes: reported, not failing
    (repo / "results" / "bench").mkdir()
    assert states(repo)["bench"][0] == "no provenance"
    done = study(repo, "--check")
    assert done.returncode == 1
    assert "bench                  no provenance: no provenance.json" in done.stdout


@pytest.mark.parametrize(
    "args,message",
    [
        (["nope"], "nope: no such study"),
        ([], "give exactly one of"),
        (["toy", "--check"], "give exactly one of"),
    ],
)
def test_bad_input(tmp_path, args, message):
    repo = make_repo(tmp_path)
    done = study(repo, *args)
    assert done.returncode == 2
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not (repo / "results").exists()


def test_real_study_records_its_code_and_inputs(tmp_path):
    """gdop_vs_error on a tiny budget: the provenance names the simulator and the search layout."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "gdop_study", ROOT / "studies/gdop_vs_error/run.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    search = tmp_path / "search"
    search.mkdir()
    (search / "best.json").write_text((ROOT / "results" / "search" / "best-n12.json").read_text())
    out = tmp_path / "out"
    module.main(["--seeds", "1", "--duration", "0.5", "--search", str(search), "--out", str(out)])
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["seeds"] == [0]
    assert "studies/gdop_vs_error/run.py" in prov["code"]
    assert any(k.startswith("gfopt/simulate/") for k in prov["code"])
    assert "gfopt/catalogue/data/hm2017-proposed.json" in prov["code"]
    assert set(prov["outputs"]) == {"summary.json", "table.csv", "table.md", "gdop_vs_error.png"}
    # the search layout is outside the repository here: counted by its folder listing only
    # when inside; the recorded inputs are repository files
    assert all(not k.startswith("/") for k in prov["inputs"])


def test_check_sees_every_recorded_kind_of_change(tmp_path):
    """gfopt/ code, a script loaded by path (with its byte code cached), a binary input."""
    repo = make_repo(tmp_path)
    import py_compile

    lib.run_study("toy", repo)
    # with the helper's byte code cached, the run reads the .pyc alone: still the helper
    py_compile.compile(str(repo / "studies" / "toy" / "helper.py"), doraise=True)
    lib.run_study("toy", repo)
    prov_path = repo / "results" / "toy" / "provenance.json"
    assert "studies/toy/helper.py" in json.loads(prov_path.read_text())["code"]
    assert states(repo)["toy"] == ("current", ())
    (repo / "studies" / "toy" / "helper.py").write_text("OFFSET = -3.0\n")
    assert states(repo)["toy"] == ("stale", ("code studies/toy/helper.py changed",))
    lib.run_study("toy", repo)
    (repo / "studies" / "toy" / "blob.bin").write_bytes(b"\x00\x02")
    assert states(repo)["toy"] == ("stale", ("input studies/toy/blob.bin changed",))
    lib.run_study("toy", repo)
    # a gfopt module that differs from the one the run imported
    prov = json.loads(prov_path.read_text())
    prov["code"]["gfopt/_atomic.py"] = "sha256:" + "0" * 64
    prov_path.write_text(json.dumps(prov))
    assert states(repo)["toy"] == ("stale", ("code gfopt/_atomic.py changed",))


def test_check_compares_the_environment_with_the_lock(tmp_path):
    repo = make_repo(tmp_path)
    lib.run_study("toy", repo)
    assert states(repo)["toy"] == ("current", ())
    prov_path = repo / "results" / "toy" / "provenance.json"
    prov = json.loads(prov_path.read_text())
    prov["packages"]["numpy"] = "1.0.0"
    del prov["packages"]["pyarrow"]
    prov_path.write_text(json.dumps(prov))
    from importlib import metadata

    numpy, pyarrow = metadata.version("numpy"), metadata.version("pyarrow")
    assert states(repo)["toy"] == (
        "stale",
        (
            f"environment: numpy 1.0.0 (locked {numpy})",
            f"environment: pyarrow not recorded (locked {pyarrow})",
        ),
    )
    done = study(repo, "--check")
    assert done.returncode == 1
    line = next(x for x in done.stdout.splitlines() if x.startswith("toy"))
    assert line == (
        f"toy                    stale: made in another environment than "
        f"requirements.lock (numpy 1.0.0 (locked {numpy}); 1 locked packages "
        f"not recorded)"
    )
    # without a lock file nothing can be current
    lib.run_study("toy", repo)
    (repo / "requirements.lock").unlink()
    assert states(repo)["toy"] == (
        "stale",
        ("environment: no requirements.lock to compare it with",),
    )


def test_study_refuses_another_environment(tmp_path):
    repo = make_repo(tmp_path)
    write_lock(repo, numpy="1.0.0")
    done = study(repo, "toy")
    assert done.returncode == 2
    assert "requirements.lock: this environment differs from the lock in 1 packages" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert not (repo / "results" / "toy").exists()
    with pytest.raises(lib_error(), match="differs from the lock"):
        lib.run_study("toy", repo)
    done = study(repo, "toy", "--unlocked")
    assert done.returncode == 0, done.stderr
    assert states(repo)["toy"][0] == "stale"  # made outside the lock
    (repo / "requirements.lock").unlink()
    assert study(repo, "toy").returncode == 2


def test_study_refuses_inputs_from_results_that_are_not_current(tmp_path):
    """A result folder without provenance (or a stale one) does not pass into a study."""
    repo = make_repo(tmp_path)
    after = repo / "studies" / "after"
    after.mkdir()
    after.joinpath("run.py").write_text(
        '"""Reads the toy result."""\nimport argparse\nfrom pathlib import Path\n'
        "def main(argv=None):\n    p = argparse.ArgumentParser()\n    p.add_argument('--out', type=Path)\n"
        "    a = p.parse_args(argv)\n    a.out.mkdir(parents=True, exist_ok=True)\n"
        "    (a.out / 'copy.txt').write_text(Path('results/toy/sum.txt').read_text())\n"
    )
    lib.run_study("toy", repo)
    lib.run_study("after", repo)
    before = (repo / "results" / "after" / "copy.txt").read_text()
    (repo / "results" / "toy" / "provenance.json").unlink()
    (repo / "results" / "toy" / "sum.txt").write_text("999999\n")
    with pytest.raises(lib_error(), match=r"read results/toy/, which is missing"):
        lib.run_study("after", repo)
    assert (repo / "results" / "after" / "copy.txt").read_text() == before
    done = study(repo, "--check")
    assert (
        done.returncode == 1 and "toy                    missing: no provenance.json" in done.stdout
    )


def lib_error():
    from gfopt.errors import GfoptError

    return GfoptError


def test_the_lock_is_this_environment_and_pins_every_dependency():
    """requirements.lock pins every declared dependency (test extra included), exactly as
    installed here; the README's test command installs it."""
    import re
    import tomllib

    from gfopt.study import provenance

    lock = provenance.read_lock(ROOT)
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    for requirement in [*project["dependencies"], *project["optional-dependencies"]["test"]]:
        name = provenance.normalise(re.match(r"[A-Za-z0-9_.-]+", requirement).group())
        assert name in lock, f"{name} is not in requirements.lock"
    assert provenance.environment_differences(provenance.installed_versions(), lock) == []
    text = (ROOT / "requirements.lock").read_text()
    assert text.count("==") == len(lock) and "--hash=sha256:" in text
