"""Machinery every MuJoCo model of the drop shares: the import guard, the cushion callback and its lock,
MuJoCo's warnings turned into failures, and the base class with availability and versions.

The cushion force acts through an actuator on the main body's slide with ``biastype="user"``: its ``biasprm``
holds the law (:func:`cushion_bias`: k0, e, unilateral, c, curve, the slots ``BIAS_*``) and the global
``mjcb_act_bias`` callback returns ``-F(y1, y1_t)``. Without the callback (the MJCF opened on its own) MuJoCo's
user bias is zero: the cushion is inactive. The callback is a small C function compiled once with the C compiler,
if there is one, against the headers that ship with the mujoco wheel, and handed over as a ctypes function pointer
(the bindings install it directly, no Python per step); else a Python callback (~1.5 µs per step more, ``crossval
bench``) is used. MuJoCo's callbacks are process-global, so one drop at a time holds :data:`CALLBACK_LOCK`.

``biasprm[2]`` is never used (:data:`BIAS_MUJOCO_DAMPRATIO`, always 0).  MuJoCo's ``mj_setConst``, which the
compiler runs, takes any actuator whose ``gainprm[0] == -biasprm[1]`` for a position servo and a positive
``biasprm[2]`` for its damping *ratio*, and overwrites that slot with ``-ratio 2 sqrt(kp m)``, whatever the bias
type.  The cushion's gain is 0, so ``biasprm[1] = e = 0`` (a linear cushion, or a measured curve whose unused
``e`` is 0) made it "position-like" with kp = 0: the unilateral flag that lay in slot 2 became ``-0``, and the
compiled callback ran a bilateral cushion that pulled the product back after lift-off, while the Python
callback (which reads the scenario, not ``biasprm``) was right (issue 21).

Every run of the compiled callback is guarded (:func:`verify_cushion`): before stepping, the model's own
``biasprm`` and curve numeric are checked against what :func:`cushion_bias` and :func:`curve_numeric` wrote, and
the installed callback is evaluated through the run's ``mjModel`` / ``mjData`` on a few hundred states (both
signs of y1 and y1_t, zero, every curve knot and midpoint, beyond the curve, lift-off states, the pulse's times)
against the Python law of :func:`cushion_law`; a disagreement beyond round-off fails the run with an
:class:`~crossval.errors.EngineFailure` saying where and why, instead of returning its numbers.  Measured cost
(this 2-core machine, best of 20): 0.3 ms for the cubic law (153 states; 0.10 % of hao_chen_2015's 0.30 s chain
drop, 0.02 % of its flex drop), 1.6 ms for tabulated_cushion's 33-point curve (705 states; 0.39 % of its 0.42 s
chain drop, 0.11 % of the flex one); whole runs with and without it are within timing noise.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import hashlib
import math
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from ...errors import EngineFailure, SettingsError, UnsupportedScenario
from ...io import trusted as _trusted, user_cache_folder as _cache_folder
from ...scenario import Scenario
from ..base import Engine, main_body_factor, pulse_push, slide_force

try:
    import mujoco
except ImportError as _exc:  # the engines report themselves unavailable; the tool keeps working
    mujoco = None
    IMPORT_ERROR = f"mujoco is not installed ({_exc})"

#: settings name -> MuJoCo's ``mjtIntegrator`` member (a name: this module imports without mujoco)
INTEGRATORS = {"euler": "mjINT_EULER", "implicit": "mjINT_IMPLICIT", "implicitfast": "mjINT_IMPLICITFAST",
               "rk4": "mjINT_RK4", "discrete": "mjINT_DISCRETE"}
#: stable ``omega_max h`` with explicit undamped stiffness: symplectic Euler 2 (also the implicit family,
#: implicit in damping only), classical RK4 2 sqrt(2); ``discrete`` takes stiffness implicitly
STABILITY_LIMIT = {"euler": 2.0, "implicit": 2.0, "implicitfast": 2.0, "rk4": 2.0 * math.sqrt(2.0)}
#: MuJoCo's callbacks are process-global: one drop at a time
CALLBACK_LOCK = threading.Lock()


class MujocoBase(Engine):
    """Availability and versions of every MuJoCo-based engine."""

    def availability(self) -> tuple[bool, str]:
        if mujoco is None:
            return False, IMPORT_ERROR
        return True, f"mujoco {mujoco.__version__}"

    def versions(self) -> dict[str, str]:
        return {**super().versions(), "mujoco": mujoco.__version__ if mujoco else "absent"}


def pulse_force(scenario: Scenario):
    """The slide's generalized force of a prescribed pulse, ``-F(t)`` of :func:`crossval.engines.base.pulse_push`
    (the slide's qpos is y1, so it gives ``y1_tt = -peak sin(pi t / T)``)."""
    push = pulse_push(scenario)
    return lambda t: -push(t)


#: ``biasprm`` slots of the cushion actuator, read by the C callback; with ``BIAS_PULSE`` set the actuator is the
#: prescribed pulse instead (amplitude and duration in its two slots).  Slot 2 is left 0 on purpose: MuJoCo's
#: compiler rewrites a positive ``biasprm[2]`` as a damping ratio when ``gainprm[0] == -biasprm[1]`` (module
#: docstring), which the cushion's zero gain meets whenever ``e = 0``
BIAS_K0, BIAS_E, BIAS_MUJOCO_DAMPRATIO, BIAS_UNILATERAL, BIAS_DAMPING, BIAS_CURVE, BIAS_CURVE_ID, BIAS_PULSE, \
    BIAS_AMPLITUDE, BIAS_DURATION = range(10)
#: the slots' names, for the C source and for the guard's messages
BIAS_SLOTS = ("k0", "e", "mujoco_dampratio", "unilateral", "damping", "curve", "curve_id", "pulse", "amplitude",
              "duration")
#: name of the numeric element holding a measured cushion curve (count, compressions, forces, PCHIP slopes)
CURVE_NUMERIC = "cushion_curve"


def cushion_bias_parameters(scenario: Scenario) -> list[float]:
    """The law's leading ``biasprm`` slots (k0, e, 0, unilateral, c, curve?), scaled for one-way coupling."""
    factor = main_body_factor(scenario)
    cushion = scenario.cushion
    return [factor * cushion.k0, factor * cushion.e, 0.0, 1.0 if cushion.contact == "unilateral" else 0.0,
            factor * cushion.damping, 0.0 if cushion.is_cubic else 1.0]


def cushion_bias(scenario: Scenario, curve_id: int = 0) -> np.ndarray:
    """The whole ``biasprm`` (``mjNBIAS`` slots) of the actuator ``cushion``: the law of
    :func:`cushion_bias_parameters` with the curve's numeric id ``curve_id``, or for a prescribed pulse the flag,
    amplitude and duration of the pulse.  ``BIAS_MUJOCO_DAMPRATIO`` stays 0 in both."""
    if mujoco.mjNBIAS < len(BIAS_SLOTS):
        raise EngineFailure(f"mujoco {mujoco.__version__}: the cushion needs {len(BIAS_SLOTS)} actuator bias slots, "
                            f"this MuJoCo has mjNBIAS = {mujoco.mjNBIAS}")
    bias = np.zeros(mujoco.mjNBIAS)
    if scenario.excitation.prescribed:
        bias[[BIAS_PULSE, BIAS_AMPLITUDE, BIAS_DURATION]] = 1.0, pulse_push(scenario).amplitude, \
            scenario.excitation.duration
        return bias
    parameters = cushion_bias_parameters(scenario)
    bias[:len(parameters)] = parameters
    if not scenario.cushion.is_cubic:
        bias[BIAS_CURVE_ID] = curve_id
    return bias


def curve_numeric(scenario: Scenario) -> list[float]:
    """The measured curve as the C callback reads it: ``n, x_1..x_n, f_1..f_n, d_1..d_n`` with ``d`` the PCHIP
    slopes at the points, so the callback's cubic Hermite pieces are the PCHIP interpolant itself."""
    cushion = scenario.cushion
    table = np.asarray(cushion.curve_table, dtype=float)
    slopes = cushion.elastic_stiffness(table[:, 0])
    factor = main_body_factor(scenario)
    return [float(len(table)), *table[:, 0], *(factor * table[:, 1]), *(factor * np.asarray(slopes))]


#: why MuJoCo's polynomial springs (``mujoco-native``) cannot be a measured curve or a viscous cushion
NATIVE_SPRING_REFUSAL = ("mujoco-native: MuJoCo's polynomial spring is k0 y + e y^3 only: a measured curve or a "
                         "viscous cushion needs the actuator callback; use the mujoco engine")
#: the cushion features the native springs do not model, with that reason (``NativeEngine.CAPABILITIES``)
NATIVE_SPRING_REFUSALS = {"cushion-curve": NATIVE_SPRING_REFUSAL, "cushion-damping": NATIVE_SPRING_REFUSAL}
#: how the cushion enters a model: the user-bias actuator (with the callback below) or MuJoCo's own springs
CUSHION_KINDS = ("actuator", "native")
#: lower end of the unilateral cushion tendon's dead band [m]: unreachable, so the band is (-inf, 0]
DEAD_BAND_LOWER = -1e6
def add_cushion(spec, scenario: Scenario, kind: str = "actuator", slide: str = "drop") -> None:
    """Add the cushion ``F(y1) = k0 y1 + e y1^3`` on the slide ``slide`` (qpos = y1) to ``spec``.

    ``actuator``: the actuator ``cushion`` with a user bias, ``biasprm`` = :func:`cushion_bias`; it acts only while
    the callback (:func:`cushion_callback`) is installed; for a prescribed pulse (``excitation.kind``) it carries the
    pulse instead (``BIAS_PULSE``), a function of time.  ``native``: MuJoCo's polynomial springs, no callback:
    MuJoCo's spring force is ``-x (k + p1 x + p2 x^2)``, so the coefficients ``(k0, 0, e)`` give ``-(k0 x + e x^3)``;
    bilateral on the slide itself (joint stiffness, ``x = y1``), unilateral on a fixed tendon ``cushion`` of length
    ``y1`` whose spring has the dead band ``springlength = (DEAD_BAND_LOWER, 0)``: ``x = y1`` for ``y1 > 0`` and
    exactly 0 (no force) for ``y1 <= 0``.  Both scaled by :func:`main_body_factor` for one-way coupling.  A
    prescribed pulse under ``native`` is the motor actuator ``pulse`` on the slide, its ``ctrl`` set to
    :func:`pulse_force` before every step (MuJoCo has no force that is a function of time without a callback).
    """
    if scenario.excitation.prescribed:
        if kind == "actuator":
            spec.add_actuator(name="cushion", target=slide, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              gainprm=np.zeros(mujoco.mjNGAIN), biastype=mujoco.mjtBias.mjBIAS_USER,
                              biasprm=cushion_bias(scenario))
        else:
            spec.add_actuator(name="pulse", target=slide, trntype=mujoco.mjtTrn.mjTRN_JOINT, ctrllimited=False)
        return
    if kind == "actuator":
        curve_id = len(spec.numerics)  # the numeric's id once compiled (ids follow the order; verify_cushion checks)
        if not scenario.cushion.is_cubic:
            spec.add_numeric(name=CURVE_NUMERIC, data=curve_numeric(scenario))
        spec.add_actuator(name="cushion", target=slide, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gainprm=np.zeros(mujoco.mjNGAIN), biastype=mujoco.mjtBias.mjBIAS_USER,
                          biasprm=cushion_bias(scenario, curve_id))
        return
    if kind != "native":
        raise ValueError(f"cushion kind must be one of {CUSHION_KINDS}, got {kind!r}")
    from .native import NativeEngine  # its declared capabilities: the same refusal as its supports()

    reason = NativeEngine.CAPABILITIES.refusal(NativeEngine.name, scenario)
    if reason:
        raise UnsupportedScenario(reason)
    factor = main_body_factor(scenario)
    coefficients = [factor * scenario.cushion.k0, 0.0, factor * scenario.cushion.e]
    if scenario.cushion.contact == "unilateral":
        tendon = spec.add_tendon(name="cushion", stiffness=coefficients, springlength=[DEAD_BAND_LOWER, 0.0])
        tendon.wrap_joint(slide, 1.0)
    else:
        spec.joint(slide).stiffness = coefficients


# ------------------------------------------------------------------------------------------- the callback
_C_BODY = r"""
/* cushion force -F(y1, y1_t) on the slide, the law in biasprm (slots SLOT_*, crossval's BIAS_*): with CURVE != 0
   the elastic force is the cubic Hermite interpolation of the numeric element number CURVE_ID (n, x[n], f[n], d[n]),
   odd in y, continued linearly beyond its last point, else K0 y + E y^3; then + DAMPING y1_t; a UNILATERAL cushion
   pushes only, and only for y > 0. PULSE != 0: a prescribed half-sine instead, -AMPLITUDE sin(pi t / DURATION) for
   0 <= t <= DURATION. Slot 2 is never read: MuJoCo's compiler may rewrite it (a position servo's damping ratio).
   No MuJoCo function is called: the library links against libm only. */
static mjtNum curve_force(const mjModel* m, int id, mjtNum y) {
  const mjtNum* c = m->numeric_data + m->numeric_adr[id];
  int n = (int)c[0];
  const mjtNum *x = c + 1, *f = c + 1 + n, *d = c + 1 + 2 * n;
  mjtNum s = y < 0 ? -1 : 1, a = y < 0 ? -y : y;
  if (a >= x[n - 1]) return s * (f[n - 1] + d[n - 1] * (a - x[n - 1]));
  int lo = 0, hi = n - 1;
  while (hi - lo > 1) { int mid = (lo + hi) / 2; if (x[mid] <= a) lo = mid; else hi = mid; }
  mjtNum h = x[hi] - x[lo], t = (a - x[lo]) / h, t2 = t * t, t3 = t2 * t;
  return s * ((2 * t3 - 3 * t2 + 1) * f[lo] + (t3 - 2 * t2 + t) * h * d[lo]
              + (-2 * t3 + 3 * t2) * f[hi] + (t3 - t2) * h * d[hi]);
}
mjtNum crossval_cushion_bias(const mjModel* m, const mjData* d, int id) {
  const mjtNum* p = m->actuator_biasprm + id * mjNBIAS;
  if (p[SLOT_PULSE] != 0) {
    mjtNum t = d->time;
    return (t >= 0 && t <= p[SLOT_DURATION])
        ? -p[SLOT_AMPLITUDE] * sin(3.14159265358979323846 * t / p[SLOT_DURATION]) : 0;
  }
  mjtNum y = d->actuator_length[id], v = d->actuator_velocity[id];
  if (p[SLOT_UNILATERAL] != 0 && y <= 0) return 0;
  mjtNum force = (p[SLOT_CURVE] != 0 ? curve_force(m, (int)p[SLOT_CURVE_ID], y)
                                     : p[SLOT_K0] * y + p[SLOT_E] * y * y * y) + p[SLOT_DAMPING] * v;
  if (p[SLOT_UNILATERAL] != 0 && force < 0) return 0;
  return -force;
}
"""
#: the callback's C source: the slots' numbers from ``BIAS_SLOTS`` (one definition of the layout), then the code
_C_SOURCE = ("#include <math.h>\n#include <mujoco/mujoco.h>\n"
             + "".join(f"#define SLOT_{name.upper()} {slot}\n" for slot, name in enumerate(BIAS_SLOTS))
             + _C_BODY)
_C_CALLBACK: list = []  # [(library, function pointer) or the reason there is none], once tried
#: private build folders of this process (used where the per-user cache cannot be trusted), removed at exit
_PRIVATE: list = []


def _c_callback():
    """The compiled cushion callback as a ctypes function pointer, or None where it cannot be built
    (:func:`c_callback_unavailable` says why)."""
    if not _C_CALLBACK:
        _C_CALLBACK.append(_build_c_callback())
    return _C_CALLBACK[0][1] if isinstance(_C_CALLBACK[0], tuple) else None


def c_callback_unavailable() -> str:
    """Why the compiled callback cannot be used here ("" if it can)."""
    _c_callback()
    return "" if isinstance(_C_CALLBACK[0], tuple) else _C_CALLBACK[0]


def _private_folder() -> Path:
    """A folder only this process's user can use (``tempfile.mkdtemp``: mode 0700), removed when the process ends."""
    folder = Path(tempfile.mkdtemp(prefix="crossval-callback-"))
    if not _PRIVATE:
        atexit.register(lambda: [shutil.rmtree(f, ignore_errors=True) for f in _PRIVATE])
    _PRIVATE.append(folder)
    return folder


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _build_c_callback():
    """Compile (or reuse) the cushion callback; never load a library that cannot be verified. Returns (library,
    function pointer), or the reason there is none (no compiler, no headers, a failed compile).

    The cache is a per-user folder (mode 0700) that this user owns, nobody else can write, and no one else can
    reach into (:func:`_cache_folder`); beside each library lies the SHA-256 of what this process family built. A
    library is loaded only if the file and its digest are this user's, nobody else can write them, and the file's
    digest matches the recorded one; otherwise it is rebuilt (a planted or truncated file is replaced, never run).
    Where the cache cannot be made or trusted, the library is built in a private temporary folder and used by this
    process only.
    """
    compiler = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    include = Path(mujoco.__file__).parent / "include"
    if not compiler:
        return f"no C compiler on PATH ({os.environ.get('CC', 'cc')} or gcc)"
    if not (include / "mujoco" / "mujoco.h").is_file():
        return f"the mujoco headers are missing ({include / 'mujoco' / 'mujoco.h'})"
    # the struct layout is the wheel's: key the cached library on the source and the mujoco version
    key = hashlib.sha256((_C_SOURCE + mujoco.__version__).encode()).hexdigest()[:16]
    cache = _cache_folder()
    try:
        folder = cache or _private_folder()
    except OSError as exc:
        return f"no folder to build it in (the cache cannot be trusted and a temporary folder cannot be made: {exc})"
    library = folder / f"mujoco-cushion-{key}.so"
    recorded = library.with_suffix(".so.sha256")
    verified = (cache is not None and _trusted(library) and _trusted(recorded)
                and recorded.read_text().strip() == _digest(library))
    if not verified:
        with tempfile.TemporaryDirectory() as work:
            source, built = Path(work) / "cushion.c", Path(work) / "cushion.so"
            source.write_text(_C_SOURCE)
            try:
                subprocess.run([compiler, "-O2", "-shared", "-fPIC", f"-I{include}", str(source), "-o", str(built), "-lm"],
                               check=True, capture_output=True, timeout=60)
                digest = _digest(built)
                for target, write in ((recorded, lambda p: p.write_text(digest + "\n")),
                                      (library, lambda p: shutil.copyfile(built, p))):
                    staged = target.with_name(f"{target.name}.{os.getpid()}.tmp")
                    write(staged)
                    os.chmod(staged, 0o600 if target is recorded else 0o700)
                    os.replace(staged, target)  # atomic: a concurrent process never loads half a file
            except subprocess.CalledProcessError as exc:
                error = " ".join(exc.stderr.decode(errors="replace").split())[:200] if exc.stderr else ""
                return f"the compile failed ({compiler}: {error or f'exit {exc.returncode}'})"
            except (OSError, subprocess.SubprocessError) as exc:
                return f"the compile failed ({type(exc).__name__}: {exc})"
        if _digest(library) != digest:  # replaced between our write and our load
            return f"the library {library} changed between its build and its load"
    try:
        lib = ctypes.CDLL(str(library))
    except OSError as exc:
        return f"the library {library} cannot be loaded ({exc})"
    signature = ctypes.CFUNCTYPE(ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int)
    return lib, ctypes.cast(lib.crossval_cushion_bias, signature)


def cushion_law(scenario: Scenario):
    """The actuator's bias as a function of the slide's state, ``law(y1, y1_t, t) -> -F``: the simulator-agnostic
    :func:`crossval.engines.base.slide_force`.  The Python callback and the compiled callback's guard
    (:func:`verify_cushion`) both evaluate it."""
    return slide_force(scenario)


def python_callback(scenario: Scenario):
    """Cushion bias ``-F(y1)`` as a Python callback (MuJoCo calls it once per actuator per forward)."""
    law = cushion_law(scenario)
    if scenario.excitation.prescribed:
        return lambda model, data, actuator_id: law(0.0, 0.0, float(data.time))

    def bias(model, data, actuator_id):
        return law(float(data.actuator_length[actuator_id]), float(data.actuator_velocity[actuator_id]))

    return bias


def cushion_callback(scenario: Scenario, kind: str):
    """(callback, "c" or "python") for ``mujoco.set_mjcb_act_bias``."""
    if kind in ("fastest", "c"):
        compiled = _c_callback()
        if compiled is not None:
            return compiled, "c"
        if kind == "c":
            raise SettingsError(f"mujoco.callback: 'c' cannot be used here: {c_callback_unavailable()}; use "
                                "'python'")
    return python_callback(scenario), "python"


# ---------------------------------------------------------------------------------------------- the guard
#: the compiled callback against the Python law, relative to the largest |force| among the guard's states: the two
#: evaluate the same formulas in double precision (C: the Hermite form of the PCHIP pieces and the pre-scaled
#: one-way coefficients; scipy: the pieces' power form, the factor applied after), measured <= 4e-16 on every shipped
#: scenario and ~400 generated ones (tests/test_mujoco_guard.py); a different law differs by O(1)
GUARD_RTOL = 1e-9
#: states also run through the whole of ``mj_forward`` (slide qpos / qvel -> transmission -> bias): the rest go
#: through MuJoCo's actuation stage alone (``mj_fwdActuation``, ~1 µs against 10-50 µs for ``mj_forward``)
GUARD_FULL_STATES = 4


def guard_states(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(y1, y1_t, t) at which :func:`verify_cushion` evaluates the callback: y1 and y1_t of both signs and zero,
    small, up to the peak compression and beyond it (4 x), every curve knot, just past it and the midpoints,
    beyond the curve's end; lift-off states (y1 > 0 moving up, y1 < 0 either way); a pulse's times (before, on,
    after it)."""
    v0 = scenario.initial_velocity
    if scenario.excitation.prescribed:
        T = scenario.excitation.duration
        t = np.r_[-1e-9 * T, np.linspace(0.0, T, 17), T * (1 + 1e-12), 1.5 * T, scenario.drop.duration]
        y = np.r_[0.0, 0.01, -0.01]
        t, y = np.repeat(t, y.size), np.tile(y, t.size)
        return y, np.where(y > 0, v0, -v0), t
    cushion, beam = scenario.cushion, scenario.beam
    if cushion.is_cubic:
        from ...reference.modes import duffing_amplitude

        mass = scenario.main_body.mass + (0.0 if scenario.one_way else beam.beam_mass + beam.tip_mass)
        reach = (duffing_amplitude(mass, cushion.k0, cushion.e, v0) if cushion.k0 > 0 or cushion.e > 0
                 else v0 * scenario.drop.duration)
    else:
        reach = float(cushion.curve_table[-1][0])
    sizes = reach * np.array([1e-9, 0.01, 0.25, 0.5, 1.0, 1.5, 2.0, 4.0])
    y_grid = np.r_[0.0, sizes, -sizes]
    v_grid = v0 * np.array([0.0, 1e-6, -1e-6, 0.1, -0.1, 1.0, -1.0, 3.0, -3.0])
    y, v = np.repeat(y_grid, v_grid.size), np.tile(v_grid, y_grid.size)
    if not cushion.is_cubic:
        x = np.asarray(cushion.curve_table, dtype=float)[:, 0]
        knots = np.r_[x, x * (1 + 1e-9), 0.5 * (x[1:] + x[:-1])]
        y_knots = np.r_[knots, -knots]
        v_knots = v0 * np.array([0.0, -0.1, 1.0])
        y = np.r_[y, np.repeat(y_knots, v_knots.size)]
        v = np.r_[v, np.tile(v_knots, y_knots.size)]
    return y, v, np.zeros_like(y)


def _model_problems(model, scenario: Scenario, actuator: int) -> list[str]:
    """What in the compiled model differs from what :func:`add_cushion` wrote (biasprm, gain, the curve)."""
    problems = []
    curve_id = 0
    if not scenario.cushion.is_cubic and not scenario.excitation.prescribed:
        curve_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, CURVE_NUMERIC)
        if curve_id < 0:
            problems.append(f"the model has no numeric '{CURVE_NUMERIC}' (the measured curve)")
        else:
            adr, size = model.numeric_adr[curve_id], model.numeric_size[curve_id]
            held, wrote = model.numeric_data[adr:adr + size], np.asarray(curve_numeric(scenario))
            if held.shape != wrote.shape or not np.array_equal(held, wrote):
                problems.append(f"its numeric '{CURVE_NUMERIC}' is not the curve crossval wrote")
    wrote, held = cushion_bias(scenario, max(curve_id, 0)), model.actuator_biasprm[actuator]
    for slot in np.nonzero(held != wrote)[0]:
        name = BIAS_SLOTS[slot] if slot < len(BIAS_SLOTS) else "unused"
        problems.append(f"biasprm[{slot}] ({name}) is {float(held[slot])!r} in the compiled model, crossval wrote "
                        f"{float(wrote[slot])!r}")
    if (np.any(model.actuator_gainprm[actuator] != 0)
            or model.actuator_biastype[actuator] != mujoco.mjtBias.mjBIAS_USER):
        problems.append("the actuator's gain is not zero or its bias is not the user bias")
    return problems


def verify_cushion(engine: str, model, data, scenario: Scenario, kind: str) -> None:
    """Fail the run (:class:`EngineFailure`) unless the installed compiled callback computes the cushion law.

    Call it with the callback installed (inside :func:`cushion_installed`), on the run's own ``mjModel`` and
    ``mjData``, before stepping (the run resets ``data`` to its keyframe afterwards).  It checks that the model holds
    what crossval wrote (``biasprm``, gain, the curve's numeric), then evaluates the bias through MuJoCo at the
    :func:`guard_states` (a few through the whole ``mj_forward``, the rest through ``mj_fwdActuation``) against
    :func:`cushion_law`, to :data:`GUARD_RTOL` of the largest force.  ``kind = "python"``: nothing to check (the
    Python callback *is* the law, and reads no ``biasprm``).
    """
    if kind != "c":
        return
    actuator = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "cushion")
    if actuator < 0:
        raise EngineFailure(f"{engine}: the model has no actuator 'cushion' for the compiled cushion callback")
    problems = _model_problems(model, scenario, actuator)
    y, v, t = guard_states(scenario)
    expected = np.asarray(cushion_law(scenario)(y, v, t), dtype=float)
    got = np.empty_like(expected)
    slide = model.joint("drop")
    qpos, dof = slide.qposadr[0], slide.dofadr[0]
    for i in range(min(GUARD_FULL_STATES, y.size)):  # the whole pipeline: the slide's state reaches the bias
        data.qpos[:], data.qvel[:] = model.qpos0, 0.0
        data.qpos[qpos], data.qvel[dof], data.time = y[i], v[i], t[i]
        mujoco.mj_forward(model, data)
        got[i] = data.actuator_force[actuator]
        if data.actuator_length[actuator] != y[i] or data.actuator_velocity[actuator] != v[i]:
            problems.append(f"the actuator's length / velocity ({float(data.actuator_length[actuator])!r}, "
                            f"{float(data.actuator_velocity[actuator])!r}) are not the slide's ({float(y[i])!r}, "
                            f"{float(v[i])!r})")
    length, velocity, force = data.actuator_length, data.actuator_velocity, data.actuator_force
    for i in range(GUARD_FULL_STATES, y.size):  # MuJoCo's actuation stage calls the installed callback
        length[actuator], velocity[actuator], data.time = y[i], v[i], t[i]
        mujoco.mj_fwdActuation(model, data)
        got[i] = force[actuator]
    undefined = ~np.isfinite(expected)
    if undefined.any():  # the law itself has no value there: say so, not that the library differs
        first = np.argmax(undefined)
        problems.append(f"the law (Cushion.force) is not finite at {int(undefined.sum())} of {y.size} states (first "
                        f"y1 = {y[first]:.6g} m): the cushion curve is not defined there (does it start at (0, 0)?)")
    scale = float(np.max(np.abs(expected[~undefined]))) if (~undefined).any() else 0.0
    tolerance = GUARD_RTOL * scale
    bad = np.nonzero(~undefined & ~(np.abs(got - expected) <= tolerance))[0]
    if not problems and not bad.size:
        return
    said = []
    if bad.size:
        worst = bad[np.argmax(np.where(np.isfinite(got[bad]), np.abs(got[bad] - expected[bad]), np.inf))]
        said.append(f"at {bad.size} of {y.size} states the compiled callback's bias differs from the law "
                    f"(Cushion.force): worst at y1 = {y[worst]:.6g} m, y1_t = {v[worst]:.6g} m/s, t = "
                    f"{t[worst]:.6g} s, compiled {got[worst] + 0.0:.9g} N against {expected[worst] + 0.0:.9g} N "
                    f"(tolerance {tolerance:.3g} N, {GUARD_RTOL:g} of the largest force)")
    why = problems or ["the model holds what crossval wrote (cushion_bias, curve_numeric): those parameters or the "
                       f"compiled library {_library_path()} compute another law"]
    raise EngineFailure(f"{engine}: cushion callback check failed: {'; '.join(said + why)}; the run is refused "
                        "rather than return its numbers (--opt callback=python runs the Python law)")


def _library_path() -> str:
    entry = _C_CALLBACK[0] if _C_CALLBACK else None
    return entry[0]._name if isinstance(entry, tuple) else "(none loaded)"


@contextlib.contextmanager
def cushion_installed(callback):
    """Install the cushion callback for the duration of one drop (process-global: hold the lock)."""
    with CALLBACK_LOCK:
        mujoco.set_mjcb_act_bias(callback)
        try:
            yield
        finally:
            mujoco.set_mjcb_act_bias(None)


# ---------------------------------------------------------------------------------------------- warnings
class DivergenceWatch:
    """MuJoCo resets the state on a bad qpos/qvel/qacc and carries on: count those warnings and fail visibly.

    MuJoCo's own warning text goes into the failure message, not into a ``MUJOCO_LOG.TXT`` in the working
    directory. Use as a context manager around the stepping; call :meth:`check` after each batch of steps.
    """

    def __init__(self, data):
        self._warnings = [data.warning[w] for w in (mujoco.mjtWarning.mjWARN_BADQPOS,
                                                    mujoco.mjtWarning.mjWARN_BADQVEL,
                                                    mujoco.mjtWarning.mjWARN_BADQACC)]
        self.messages: list[str] = []

    def __enter__(self):
        self._previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self.messages.append)
        return self

    def __exit__(self, *exc):
        mujoco.set_mju_user_warning(self._previous)
        return False

    def check(self, engine: str, time_s: float) -> None:
        if any(w.number for w in self._warnings):
            said = f": {self.messages[0].strip()}" if self.messages else ""
            raise EngineFailure(f"{engine}: diverged after t = {time_s:.6g} s (MuJoCo's bad qpos/qvel/qacc "
                                f"warning{said}; it reset the state); lower the time step (dt)")


def time_steps(model, variants: dict, steps: int = 5000, repeats: int = 7) -> dict[str, float]:
    """Best wall time [s] of one ``mj_step`` per cushion callback (None: bare), interleaved against load noise.

    The callbacks are process-global: call it holding :data:`CALLBACK_LOCK` (``with cushion_installed(None)``).
    """
    data = mujoco.MjData(model)
    best = dict.fromkeys(variants, math.inf)
    for _ in range(repeats):
        for name, callback in variants.items():
            mujoco.set_mjcb_act_bias(callback)
            mujoco.mj_resetDataKeyframe(model, data, model.key("impact").id)
            start = time.perf_counter()
            mujoco.mj_step(model, data, nstep=steps)
            best[name] = min(best[name], (time.perf_counter() - start) / steps)
    return best
