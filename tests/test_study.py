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

def main(argv=None):
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=Path("results/toy"))
    args = parser.parse_args(argv)
    record = provenance.start(argv)
    numbers = [float(x) for x in Path("studies/toy/data.txt").read_text().split()]
    names = sorted(p.name for p in Path("studies/toy/inputs").iterdir())
    {fail}
    write_text_atomic(args.out / "sum.txt", f"{{sum(numbers)}} {{len(names)}}\\n")
    record.write(args.out, seeds=[3, 4])
'''


def make_repo(tmp_path: Path, *, extra: str = "", fail: str = "pass") -> Path:
    folder = tmp_path / "studies" / "toy"
    (folder / "inputs").mkdir(parents=True)
    (folder / "inputs" / "a.txt").write_text("a\n")
    (folder / "data.txt").write_text("1 2 3\n")
    (folder / "run.py").write_text(TOY.format(extra=extra, fail=fail))
    return tmp_path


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
    assert "gfopt/_atomic.py" in prov["code"]
    assert not any(k.startswith("gfopt/cli") for k in prov["code"])
    assert set(prov["inputs"]) == {"studies/toy/data.txt", "studies/toy/inputs/"}
    assert set(prov["outputs"]) == {"sum.txt"}
    # nothing left beside the result folder
    assert sorted(p.name for p in (repo / "results").iterdir()) == ["toy"]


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
        "stale", ("input studies/toy/data.txt changed", "input studies/toy/inputs/ changed")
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
    assert states(repo) == {"after": ("missing", ("no results",)), "toy": ("missing", ("no results",))}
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
    assert states(repo)["bench"] == ("no provenance", ())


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

    spec = importlib.util.spec_from_file_location("gdop_study", ROOT / "studies/gdop_vs_error/run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    search = tmp_path / "search"
    search.mkdir()
    (search / "best.json").write_text(
        (ROOT / "results" / "search" / "best-n12.json").read_text()
    )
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
