"""The CLI layer (gfopt.cli._app): one place turns errors into one line and an exit status."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import typer

from gfopt.cli import _app, main
from gfopt.errors import GfoptError

CLI = Path(__file__).resolve().parents[1] / "gfopt" / "cli"


@pytest.fixture
def probe_app(monkeypatch):
    """The real app with one extra command that raises what it is told to."""
    app = typer.Typer(pretty_exceptions_enable=False, add_completion=False)
    app.callback()(lambda: None)

    @app.command()
    def fail(what: str) -> None:
        if what == "gfopt":
            raise GfoptError("bad value", where="--thing")
        if what == "exit3":
            raise typer.Exit(3)
        if what == "interrupt":
            raise KeyboardInterrupt

    monkeypatch.setattr(_app, "app", app)
    return app


@pytest.mark.parametrize(
    ("what", "status", "stderr"),
    [
        ("gfopt", 2, "gfopt: error: --thing: bad value\n"),
        ("exit3", 3, ""),
        ("interrupt", 130, ""),
        ("fine", 0, ""),
    ],
)
def test_run_maps_what_a_command_raises_to_a_status(probe_app, capsys, what, status, stderr):
    assert _app.run(["fail", what]) == status
    assert capsys.readouterr().err == stderr


def test_a_usage_error_is_one_line_with_a_hint(capsys):
    assert _app.run(["show", "--no-such-option"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gfopt: error: No such option: --no-such-option")
    assert err.endswith("(see 'gfopt show --help')\n") and err.count("\n") == 1


def test_main_exits_with_the_status_and_returns_on_success(capsys):
    main(["--version"])
    assert capsys.readouterr().out == "gfopt 0.1.0\n"
    with pytest.raises(SystemExit) as info:
        main(["show", "no-such-layout"])
    assert info.value.code == 2


def test_no_command_module_ends_a_run_or_prints_errors_itself():
    for path in sorted(CLI.glob("*.py")):
        if path.name == "_app.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                assert not (
                    node.func.attr == "exit" and getattr(node.func.value, "id", "") == "sys"
                ), path
                assert not any(k.arg == "file" for k in node.keywords), f"{path}: prints to a file"
            if isinstance(node, ast.ExceptHandler) and isinstance(node.type, ast.Name):
                assert node.type.id not in ("OSError", "Exception", "BaseException"), path


def test_command_modules_keep_annotations_evaluated():
    # typer reads every command's annotations when the app starts (even for --help);
    # as strings (PEP 563) each costs an eval, which was a tenth of the start-up.
    for path in sorted(CLI.glob("*.py")):
        tree = ast.parse(path.read_text())
        future = [
            n for n in tree.body if isinstance(n, ast.ImportFrom) and n.module == "__future__"
        ]
        assert not any(a.name == "annotations" for n in future for a in n.names), path
