"""The layer order of docs/architecture.md, enforced: import-linter's contracts in pyproject.toml hold on the
package, and break on a planted upward import (function-local, the kind that hid a 20-module cycle before)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

importlinter = pytest.importorskip("importlinter", reason="import-linter is a test dependency: pip install -e .[test]")

ROOT = Path(__file__).resolve().parent.parent
LINT = ("import sys; from importlinter.cli import lint_imports; "
        "sys.exit(lint_imports(config_filename='pyproject.toml', no_cache=True))")


def _lint(root: Path) -> subprocess.CompletedProcess:
    # a fresh interpreter, run in ``root`` with it first on the path: the package linted is the copy there
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run([sys.executable, "-c", LINT], cwd=root, env=env, capture_output=True, text=True,
                          timeout=120)


def test_the_layers_hold():
    proc = _lint(ROOT)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "0 broken" in proc.stdout


@pytest.mark.parametrize("module, planted", [
    ("reference/beam.py", "from ..studies import sweeps"),  # the reference reaching up into a study
    ("engines/base.py", "from ..validity import result_warnings"),  # an engine reaching into vv
    ("scenario.py", "from .studies import reliability"),  # the model reaching up (the old [uncertain] parser)
    ("metrics.py", "from .scenario import Scenario"),  # a signal knowing the model
    ("engines/fem.py", "from ..testing import check_engine"),  # an engine reaching up to the tests' helper
])
def test_a_planted_upward_import_breaks_them(tmp_path, module, planted):
    shutil.copytree(ROOT / "crossval", tmp_path / "crossval", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    target = tmp_path / "crossval" / module
    target.write_text(target.read_text() + f"\n\ndef _planted():\n    {planted}  # noqa\n")
    proc = _lint(tmp_path)
    assert proc.returncode == 1, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "BROKEN" in proc.stdout and module.replace("/", ".").removesuffix(".py") in proc.stdout


def test_no_study_report_or_command_branches_on_an_engine_name():
    """What an engine can do is asked of it (its capabilities, ``batchable``, ``run_batch``), never read off its
    name: no comparison with a registered engine's name in the layers above the engines."""
    import ast

    from crossval import engines

    names = set(engines.names())
    found = []
    for path in [*(ROOT / "crossval" / "studies").glob("*.py"), *(ROOT / "crossval" / "report").glob("*.py"),
                 ROOT / "crossval" / "pipeline.py", ROOT / "crossval" / "cli.py"]:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Compare) and any(isinstance(op, (ast.Eq, ast.NotEq, ast.In, ast.NotIn))
                                                     for op in node.ops):
                for side in [node.left, *node.comparators]:
                    literals = [side] if isinstance(side, ast.Constant) else \
                        list(side.elts) if isinstance(side, (ast.Tuple, ast.List, ast.Set)) else []
                    if any(isinstance(c, ast.Constant) and c.value in names for c in literals):
                        found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert found == []
