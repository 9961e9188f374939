"""A third-party engine, defined outside the package and advertised under the entry-point group
``crossval.engines``, meets the engine protocol (``crossval.testing.check_engine``, as its own tests would call
it), is listed, runs, and is compared by ``compare`` and ``all`` like a built-in one; ``check_engine`` rejects
broken engines, naming the rule."""

import importlib.util
import json
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from crossval.engines.base import Capabilities, Engine, Setting
from crossval.metrics import Tolerance
from crossval.reference.fem import solve_fem
from crossval.result import CHANNELS, TimeHistory
from crossval.testing import check_engine

#: a complete third-party engine: crossval's public Hermite FEM at a coarse mesh, declared linear so it is judged
#: against fem; 6 elements and dt = 2e-5 s put its peaks within ~0.05 % of fem (tests/test_fem.py ladders)
ENGINE_MODULE = textwrap.dedent('''
    from crossval.engines.base import Capabilities, Engine, Setting
    from crossval.metrics import Tolerance
    from crossval.reference.fem import solve_fem
    from crossval.result import CHANNELS, TimeHistory


    class CoarseFem(Engine):
        name = "coarse-fem"
        description = "third-party example: crossval's Hermite FEM at a coarse mesh, no root stress"
        SETTINGS = {"n_elements": Setting(6, "Hermite elements"), "dt": Setting(2e-5, "time step [s]")}
        LADDERS = {"quick": [{"n_elements": 4}, {"n_elements": 8}], "full": [{"n_elements": n} for n in (4, 8, 12)]}
        TOLERANCES = {c: Tolerance(0.01, 0.0, "example: 1 %") for c in ("tip_rel_disp", "tip_rel_acc")}
        # declares a channel it does not provide: root_stress is shown as "not provided"
        CAPABILITIES = Capabilities("linear", channels=tuple(c for c in CHANNELS if c != "root_stress"))

        def _run(self, scenario, settings):
            out = solve_fem(scenario, settings["n_elements"], settings["dt"])
            return TimeHistory(out["time"], {c: out[c] for c in self.CAPABILITIES.channels}, self.name,
                               scenario.name)
''')


@pytest.fixture(scope="module")
def plugin_env(tmp_path_factory):
    """PYTHONPATH with the engine module and a dist-info that advertises it (what pip install would write)."""
    root = tmp_path_factory.mktemp("plugin")
    (root / "crossval_coarse_fem.py").write_text(ENGINE_MODULE)
    info = root / "crossval_coarse_fem-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: crossval-coarse-fem\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[crossval.engines]\ncoarse-fem = crossval_coarse_fem:CoarseFem\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
    return env, root


def _crossval(env, *args, cwd=None):
    return subprocess.run([sys.executable, "-m", "crossval", *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=600)


def test_meets_the_engine_protocol(plugin_env):
    """What the third-party package's own test does: ``check_engine`` on its class (imported, not registered)."""
    spec = importlib.util.spec_from_file_location("crossval_coarse_fem", plugin_env[1] / "crossval_coarse_fem.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    result = check_engine(module.CoarseFem)
    assert result.engine == "coarse-fem" and "root_stress" not in result.channels


def test_a_built_in_engine_meets_it_too():
    from crossval.engines.fem import FemEngine

    check_engine(FemEngine)


class _Good(Engine):
    """A correct engine to break one rule at a time: the FEM at a coarse mesh (as the plugin)."""

    name = "broken-example"
    description = "check_engine's counter-examples"
    SETTINGS = {"n_elements": Setting(6, "Hermite elements"), "dt": Setting(2e-5, "time step [s]")}
    LADDERS = {"quick": [{"n_elements": 4}, {"n_elements": 8}], "full": [{"n_elements": n} for n in (4, 8, 12)]}
    TOLERANCES = {c: Tolerance(0.01, 0.0, "example: 1 %") for c in ("tip_rel_disp", "tip_rel_acc", "root_stress")}
    CAPABILITIES = Capabilities("linear")

    def channels(self, out):
        return {c: out[c] for c in CHANNELS}

    def _run(self, scenario, settings):
        out = solve_fem(scenario, settings["n_elements"], settings["dt"])
        return TimeHistory(out["time"], self.channels(out), self.name, scenario.name)


def test_the_unbroken_example_passes():
    check_engine(_Good, reference=False)


class _NoTolerances(_Good):
    TOLERANCES = {}


class _NaN(_Good):
    def channels(self, out):
        return {**super().channels(out), "tip_rel_acc": np.full_like(out["tip_rel_acc"], math.nan)}


class _WrongChannels(_Good):
    def channels(self, out):
        return {("tip_disp" if c == "tip_rel_disp" else c): v for c, v in super().channels(out).items()}


class _BadDeclarations(_Good):
    name = "bad name"
    SETTINGS = {"n_elements": Setting(6, ""), "dt": Setting(-2e-5, "time step [s]")}
    LADDERS = {"quick": [{"n_elements": 4}]}


@pytest.mark.parametrize("broken, rule, words", [
    (_NoTolerances, "TOLERANCES", "no claimed accuracy for the compared channel(s) ['tip_rel_disp', 'tip_rel_acc', "
                                  "'root_stress']"),
    (_NaN, "run", "NaN or inf"),
    (_WrongChannels, "run", "unknown channels ['tip_disp']"),
    (_BadDeclarations, "name", "without spaces"),
    (_BadDeclarations, "SETTINGS", "needs a one-line meaning"),
    (_BadDeclarations, "SETTINGS", "its default -2e-05 is not a valid value"),
    (_BadDeclarations, "LADDERS", "missing ['full']"),
])
def test_check_engine_rejects_a_broken_engine_naming_the_rule(broken, rule, words):
    with pytest.raises(AssertionError) as raised:
        check_engine(broken, reference=False)
    lines = str(raised.value).splitlines()
    assert lines[0].startswith(f"engine class {broken.__name__} breaks"), lines[0]
    assert any(line.startswith(f"  - {rule}: ") and words in line for line in lines[1:]), str(raised.value)


def test_check_engine_rejects_peaks_beyond_the_engines_own_claim():
    class Overclaiming(_Good):  # 2 elements and a coarse step: ~1 % off fem, claimed 0.001 %
        SETTINGS = {"n_elements": Setting(2, "Hermite elements"), "dt": Setting(2e-5, "time step [s]")}
        TOLERANCES = {c: Tolerance(1e-5, 0.0, "over-claimed") for c in ("tip_rel_disp", "tip_rel_acc", "root_stress")}

    with pytest.raises(AssertionError, match=r"  - accuracy: tip_rel_acc peak .* beyond its own claim"):
        check_engine(Overclaiming)


def test_listed(plugin_env):
    proc = _crossval(plugin_env[0], "list")
    assert proc.returncode == 0, proc.stderr
    line = next(l for l in proc.stdout.splitlines() if l.strip().startswith("coarse-fem"))
    assert "available" in line and "[linear]" in line


def test_runs(plugin_env):
    proc = _crossval(plugin_env[0], "run", "hao_chen_2015", "--engine", "coarse-fem", "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["engine"] == "coarse-fem" and data["not_provided"] == ["root_stress"]
    assert data["peaks"]["tip_rel_disp"]["abs"] == pytest.approx(4.076e-4, rel=2e-3)  # fem's baseline peak


def test_compared_against_the_reference_of_its_kinematics(plugin_env):
    proc = _crossval(plugin_env[0], "compare", "hao_chen_2015", "--engines", "coarse-fem", "--json")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    comparison = json.loads(proc.stdout)["comparisons"][0]
    assert comparison["reference"] == "fem" and comparison["verdict"] == "pass"
    assert comparison["not_provided"] == ["root_stress"]


def test_in_the_report_of_all(plugin_env, tmp_path):
    proc = _crossval(plugin_env[0], "all", "--scenario", "hao_chen_2015", "--engines", "coarse-fem", "--quick",
                     "--reports", str(tmp_path / "reports"))
    assert proc.returncode == 0, proc.stderr
    index = (tmp_path / "reports" / "index.md").read_text()
    assert "`coarse-fem`" in index and "not provided" in index
