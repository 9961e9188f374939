"""Batched ``mujoco-native`` drops through ``mujoco.rollout``: many drops stepped in C, on one or more threads.

What is batched.  ``mujoco-native`` (the hinge chain with the cushion as MuJoCo's own polynomial spring) has no
callback, so a drop is nothing but ``mj_step`` on its own ``MjModel`` / ``MjData``: ``mujoco.rollout`` (MuJoCo
4.0.1: :class:`mujoco.rollout.Rollout` with a pool of ``nthread`` C++ threads, the interpreter lock released while
it steps) can step many of them at once.  Members that differ only in the drop height share one compiled model
(the height enters the model only through the keyframe's slide velocity, which is the member's initial state);
members that differ in anything else that keeps the model's sizes (cushion ``k0``/``e``, masses, beam values,
``drop.gravity_during_impact``) get their own compiled model and still go through the same rollout call, which
takes one model per member.  Members whose sizes or sample plan differ (links, stiffness rule, contact, duration,
step) go through separate calls.  A prescribed pulse (``excitation.kind``) needs its ``ctrl`` recomputed before
every step: those members are run singly by the engine (``method`` ``"single"`` in the result).  A measured curve
or a viscous cushion is refused exactly as the engine refuses it (:class:`~crossval.errors.UnsupportedScenario`).

Thread safety.  A rollout thread reads its members' ``MjModel`` and writes only the ``MjData`` it owns (one per
thread).  No global MuJoCo callback is involved: the native model has no user-bias actuator, no user sensor and
no control callback, so the process-global cushion callback of the ``mujoco`` engine (and its lock) is never
called even if another drop installs it meanwhile.  That compiled C callback would itself be thread safe (it
reads ``m`` and ``d`` only, calls no MuJoCo function), but it is process-global, installed under
``CALLBACK_LOCK``; batching the ``mujoco`` engine would hold that lock for the whole batch, so this module batches
``mujoco-native`` only.  MuJoCo's warning handler (``DivergenceWatch``'s, process-global as for a single run)
may be called from a rollout thread; the bindings take the interpreter lock for it (exercised by the divergence
test).

Sampling equivalence.  The single run (``chain._simulate``) samples every ``every`` steps, after an ``mj_forward``
at the sample's state (after ``mj_step`` the accelerations and spring forces in ``mjData`` belong to the *start*
of the step).  ``mj_step`` depends on the physics state only (time, qpos, qvel; no activations, no constraints,
so no warm start), so a rollout from the same initial state records, after step ``k every``, the single run's
sample-``k`` state bit for bit; the window is stepped in chunks (a multiple of ``every`` steps, each chunk starting
from the last recorded state), which is the same sequence of ``mj_step`` calls.  At those recorded states the
channels are then evaluated exactly as the single run evaluates them: ``mj_setState`` + ``mj_forward`` and the
same reads (``qacc_smooth``, ``qfrc_spring + qfrc_damper`` on the clamp, ``site_xpos - xpos``), passed through the
engine's own ``_channels``.  Doing that at every sample would put a Python call per sample back (the single run's
cost, ~14 µs per sample against 3 µs per step); instead the rollout also records three sensors, and a screen finds
the few samples that can hold a peak:

- sensors (computed inside ``mj_step`` at the state *before* the step, so sensor row ``s`` of a chunk belongs to
  the state after ``s`` steps): ``framepos`` of the tip site relative to ``main_body`` (``tip_rel_disp``),
  ``framelinacc`` of the tip site and of ``main_body`` (``tip_rel_acc`` as their difference, ``main_acc`` less the
  accelerometer's gravity offset); ``main_disp`` is the state's slide qpos and ``root_stress`` a linear map of
  the state (the hinge and mode-tendon springs and dampers are linear; the map is read off the model);
- these are the same quantities as the exact ones by different arithmetic (measured over whole histories:
  <= 3.4e-14 of each peak; baseline, physical_drop, large_deflection, a damped beam, one-way with gravity, and
  the baseline under rk4, implicitfast and discrete);
  a sample is a candidate for a channel if its screened |value| is within ``2 delta`` of the screened maximum,
  ``delta = SCREEN_MARGIN`` x that maximum (1e-7, ~1e6 times the measured screen error): if the screen is within
  ``delta`` of the exact value everywhere, the exact peak sample is a candidate;
- the candidates (and the last sample, whose sensors would need one step past the window) are evaluated exactly;
  the peak is the exact maximum among them (first occurrence, as ``np.argmax`` in ``TimeHistory.peak``), so the
  peaks are the single run's to the last bit;
- the screen is checked at the candidates: an error above ``delta`` there makes that member evaluate every sample
  exactly (``method`` ``"rollout-exhaustive"``), so a surprise costs time, never a wrong peak.

Divergence.  ``rollout`` stops a member at its first MuJoCo warning (a bad qpos/qvel/qacc, after which MuJoCo has
reset the state) and repeats that state; the recorded time then stops increasing, which fails that member
("diverged after t = ...") and leaves the others alone.

Threads.  ``nthread = 1`` steps on the calling thread (no pool); ``nthread >= 2`` starts a pool of that many
threads, each with its own ``MjData``, for the whole call.  Members are processed in blocks sized so the
recorded states and sensor rows stay within :data:`BLOCK_BYTES`.

Measured on this machine (2 cores, otherwise idle; ``python -m crossval bench --rollout``: hao_chen_2015 at the
engine's defaults, 10 links, h = 2.99 µs, 16 731 steps and 5578 samples per drop, 16 members with heights +-20 %
sharing one model, best of 3): the Python loop of ``engine.run`` 7.76 drops/s (~11 ms of each drop is the
engine's validation), the bare loop (compiled model, ``_simulate``) 8.47 drops/s; rollout 16.3 drops/s on 1
thread (2.10x the loop, 1.93x the bare loop) and 30.9 drops/s on 2 threads (3.99x, 3.65x; 1.9x of 1 thread);
peaks identical to the loop's and between thread counts.  With another process holding one core the 2-thread
figure falls to that of 1 thread (17.3 drops/s measured).  The sensors cost ~15 % per step (3.30 against 2.88 µs),
the screen and the exact samples ~1.5 ms per member; the loop's extra cost is its Python call per sample.
"""

from __future__ import annotations

import dataclasses
import importlib
import time
from typing import Any, Mapping, Sequence

import numpy as np

from ...errors import CrossvalError, EngineFailure, SettingsError, UnsupportedScenario
from ...scenario import Scenario
from ..base import one_by_one
from .chain import _channels, _compile, _hinges, drop_spec, step_plan
from .common import DivergenceWatch, mujoco

ENGINE = "mujoco-native"
#: channels the rollout reports (those of the single run)
CHANNELS = ("main_disp", "main_acc", "tip_rel_disp", "tip_rel_acc", "root_stress")
#: screen margin relative to each channel's screened peak (module docstring): ~1e6 x the measured screen error
SCREEN_MARGIN = 1e-7
#: target steps per rollout call (rounded to whole samples): bounds the per-call buffers
CHUNK_STEPS = 4096
#: memory for one block of members: recorded sample states and sensors plus the per-call buffers
BLOCK_BYTES = 64 * 2**20
#: the three sensors added to the native model, in this order: 3 values each
SENSORS = ("rollout_tip_rel", "rollout_tip_acc", "rollout_main_acc")


def available() -> tuple[bool, str]:
    """Whether ``mujoco.rollout`` can be used, and why not."""
    if mujoco is None:
        return False, "mujoco is not installed"
    try:
        importlib.import_module("mujoco.rollout")
    except ImportError as exc:
        return False, f"mujoco {mujoco.__version__} has no mujoco.rollout ({exc})"
    return True, f"mujoco {mujoco.__version__}"


def _engine():
    from ... import engines

    return engines.get(ENGINE)


def _check_nthread(nthread: Any) -> int:
    if isinstance(nthread, bool) or not isinstance(nthread, (int, np.integer)) or nthread < 1:
        raise SettingsError(f"{ENGINE} rollout: nthread must be an integer >= 1, got {nthread!r}")
    return int(nthread)


# ---------------------------------------------------------------------------------------------- the model
def _model_key(scn: Scenario, settings: Mapping[str, Any] | None):
    """What the compiled model depends on: everything but the drop height (the keyframe velocity only)."""
    table = sorted(scn.engine_settings(ENGINE).items())
    return (scn.main_body, scn.cushion, scn.beam, dataclasses.replace(scn.drop, height=1.0), scn.coupling,
            getattr(scn, "excitation", None), repr(table), repr(sorted(dict(settings or {}).items())))


@dataclasses.dataclass
class _Model:
    """One compiled native model with the rollout sensors, and what the batch reads from it."""

    model: Any
    settings: dict
    every: int
    n_samples: int
    slide_dof: int  #: index of the slide's velocity in qvel
    qpos_at: np.ndarray  #: index in the FULLPHYSICS state of each qpos
    qvel_at: np.ndarray  #: index of each qvel
    clamp_qpos: np.ndarray  #: d(clamp spring torque)/d(qpos), exact for the linear hinge and tendon springs
    clamp_qvel: np.ndarray  #: d(clamp damper torque)/d(qvel)
    gravity_z: float
    signature: tuple  #: every size of the model, the sample plan: members with equal signatures share a call


def _build(scn: Scenario, settings: dict) -> _Model:
    spec = drop_spec(scn, settings, cushion="native")  # refuses a curve / a viscous cushion as the engine does
    sensor, obj = mujoco.mjtSensor, mujoco.mjtObj
    spec.add_sensor(name=SENSORS[0], type=sensor.mjSENS_FRAMEPOS, objtype=obj.mjOBJ_SITE, objname="tip",
                    reftype=obj.mjOBJ_BODY, refname="main_body")
    spec.add_sensor(name=SENSORS[1], type=sensor.mjSENS_FRAMELINACC, objtype=obj.mjOBJ_SITE, objname="tip")
    spec.add_sensor(name=SENSORS[2], type=sensor.mjSENS_FRAMELINACC, objtype=obj.mjOBJ_BODY, objname="main_body")
    model = _compile(spec)
    _, every, n_samples = step_plan(scn, settings)
    data = mujoco.MjData(model)
    clamp = model.joint("hinge0").dofadr[0]
    # the clamp's spring (damper) torque is linear in qpos (qvel): read its coefficients off unit perturbations
    mujoco.mj_forward(model, data)
    base_spring, base_damper = data.qfrc_spring[clamp], data.qfrc_damper[clamp]
    clamp_qpos, clamp_qvel = np.zeros(model.nq), np.zeros(model.nv)
    for j in range(model.nq):
        data.qpos[:], data.qvel[:] = model.qpos0, 0.0
        data.qpos[j] += 1e-3
        mujoco.mj_forward(model, data)
        clamp_qpos[j] = (data.qfrc_spring[clamp] - base_spring) / 1e-3
    for j in range(model.nv):
        data.qpos[:], data.qvel[:] = model.qpos0, 0.0
        data.qvel[j] = 1.0
        mujoco.mj_forward(model, data)
        clamp_qvel[j] = data.qfrc_damper[clamp] - base_damper
    sizes = tuple((name, getattr(model, name)) for name in sorted(dir(model))
                  if name.startswith("n") and isinstance(getattr(model, name), int))
    return _Model(model, settings, every, n_samples, model.joint("drop").dofadr[0],
                  1 + np.arange(model.nq), 1 + model.nq + np.arange(model.nv), clamp_qpos, clamp_qvel,
                  float(model.opt.gravity[2]), sizes + (("every", every), ("n_samples", n_samples)))


def _initial_state(built: _Model, scn: Scenario, data) -> np.ndarray:
    """The member's state at contact: the impact keyframe with the member's own slide velocity."""
    model = built.model
    mujoco.mj_resetDataKeyframe(model, data, model.key("impact").id)
    data.qvel[built.slide_dof] = scn.initial_velocity
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS.value))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS.value)
    return state


# ---------------------------------------------------------------------------------------------- exact samples
def _exact(built: _Model, scn: Scenario, states: np.ndarray, data) -> tuple[np.ndarray, dict]:
    """The single run's sample block (``chain._simulate``) at each recorded state: times and channels."""
    model = built.model
    slide, hinges = model.joint("drop"), _hinges(model)
    slide_qpos, slide_dof = slide.qposadr[0], slide.dofadr[0]
    hinge_qpos, hinge_dofs = [j.qposadr[0] for j in hinges], [j.dofadr[0] for j in hinges]
    tip_site, main_body, clamp = model.site("tip").id, model.body("main_body").id, model.joint("hinge0").dofadr[0]
    n = len(states)
    raw = {"time": np.empty(n), "y1": np.empty(n), "y1_acc": np.empty(n),
           "angle": np.empty((n, len(hinges))), "rate": np.empty((n, len(hinges))),
           "accel": np.empty((n, len(hinges))), "tip": np.empty(n), "clamp_torque": np.empty(n)}
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
    for k in range(n):
        mujoco.mj_setState(model, data, np.ascontiguousarray(states[k]), full)
        mujoco.mj_forward(model, data)
        raw["time"][k] = data.time
        raw["y1"][k], raw["y1_acc"][k] = data.qpos[slide_qpos], data.qacc_smooth[slide_dof]
        raw["angle"][k] = data.qpos[hinge_qpos]
        raw["rate"][k], raw["accel"][k] = data.qvel[hinge_dofs], data.qacc_smooth[hinge_dofs]
        raw["tip"][k] = data.site_xpos[tip_site, 2] - data.xpos[main_body, 2]
        raw["clamp_torque"][k] = data.qfrc_spring[clamp] + data.qfrc_damper[clamp]
    return raw["time"], _channels(scn, raw)


def _screen(built: _Model, scn: Scenario, states: np.ndarray, sensors: np.ndarray) -> dict[str, np.ndarray]:
    """Each channel at every sample from the recorded states and sensors (NaN where a sensor row is missing)."""
    beam = scn.beam
    qpos, qvel = states[:, built.qpos_at], states[:, built.qvel_at]
    tip_acc_z, main_acc_z = sensors[:, 5], sensors[:, 8]
    return {
        "main_disp": qpos[:, built.model.joint("drop").qposadr[0]],
        # the accelerometer's proper acceleration carries -gravity; the slide points down
        "main_acc": -(main_acc_z + built.gravity_z),
        "tip_rel_disp": -sensors[:, 2],
        "tip_rel_acc": -(tip_acc_z - main_acc_z),
        "root_stress": (qpos @ built.clamp_qpos + qvel @ built.clamp_qvel) * beam.fibre_distance / beam.second_moment,
    }


def _member_peaks(built: _Model, scn: Scenario, states: np.ndarray, sensors: np.ndarray, names, data):
    """(value, time, method) of each channel: screened candidates evaluated exactly (module docstring)."""
    screened = _screen(built, scn, states, sensors)
    last = len(states) - 1
    wanted, margins = {}, {}
    for name in names:
        size = np.abs(screened[name][:last])
        top = float(np.max(size))
        if not np.isfinite(top):  # the single run's is_finite check, on the screened history
            raise EngineFailure(f"{ENGINE}: result holds NaN or inf (diverged)")
        margins[name] = SCREEN_MARGIN * top
        wanted[name] = np.nonzero(size >= top - 2.0 * margins[name])[0]
    rows = np.union1d(np.concatenate(list(wanted.values())), [last])
    times, exact = _exact(built, scn, states[rows], data)
    method = "rollout"
    for name in names:
        inside = rows < last
        if np.any(np.abs(screened[name][rows[inside]] - exact[name][inside]) > margins[name]):
            rows = np.arange(len(states))  # the screen is off by more than its margin: every sample exactly
            times, exact = _exact(built, scn, states, data)
            method = "rollout-exhaustive"
            break
    value, when = np.empty(len(names)), np.empty(len(names))
    for c, name in enumerate(names):
        i = int(np.argmax(np.abs(exact[name])))
        value[c], when[c] = float(exact[name][i]), float(times[i])
    if not (np.all(np.isfinite(value)) and np.all(np.isfinite(when))):
        raise EngineFailure(f"{ENGINE}: result holds NaN or inf (diverged)")
    return value, when, method


# ---------------------------------------------------------------------------------------------- the batch
def _roll_block(pool, datas, members: list[tuple[Scenario, _Model]], names, exact_data, chunk_steps: int):
    """Roll one block of members (equal signatures) over the window; per member (value, time, method) or an error."""
    built0 = members[0][1]
    every, n_samples = built0.every, built0.n_samples
    models = [built.model for _, built in members]
    state0 = np.stack([_initial_state(built, scn, exact_data) for scn, built in members])
    nb, nstate = state0.shape
    nsens = built0.model.nsensordata
    samples = np.empty((nb, n_samples, nstate))
    sensors = np.full((nb, n_samples, nsens), np.nan)  # the last sample has none (module docstring)
    samples[:, 0] = state0
    total = (n_samples - 1) * every
    chunk = every * max(1, chunk_steps // every)
    buffers: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    failed: dict[int, float] = {}  #: member -> time of its last good state
    start, current = 0, state0
    with DivergenceWatch(exact_data) as watch:  # MuJoCo's warning text goes to the failure, not to a log file
        while start < total:
            nstep = min(chunk, total - start)
            if nstep not in buffers:
                buffers[nstep] = (np.empty((nb, nstep, nstate)), np.empty((nb, nstep, nsens)))
            state, sensordata = buffers[nstep]
            pool.rollout(models, datas, current, nstep=nstep, state=state, sensordata=sensordata)
            first = start // every
            count = nstep // every
            samples[:, first + 1:first + 1 + count] = state[:, every - 1::every]
            sensors[:, first:first + count] = sensordata[:, 0::every]
            # time must grow at every step: a warning stops the member and repeats its (reset) state
            times = np.concatenate([current[:, :1], state[:, :, 0]], axis=1)
            bad = np.nonzero(~np.all(np.diff(times, axis=1) > 0, axis=1))[0]
            for i in bad:
                failed.setdefault(int(i), float(times[i, np.argmax(~(np.diff(times[i]) > 0))]))
            current = state[:, -1].copy()  # a copy: the next call overwrites this buffer
            start += nstep
    # MuJoCo's warning text names the member only when one failed (the threads share the warning handler)
    said = f": {watch.messages[0].strip()}" if len(failed) == 1 and watch.messages else ""
    out = []
    for i, (scn, built) in enumerate(members):
        if i in failed:
            out.append(f"EngineFailure: {ENGINE}: diverged after t = {failed[i]:.6g} s (MuJoCo's bad qpos/qvel/qacc "
                       f"warning{said}; it reset the state); lower the time step (dt)")
            continue
        try:
            out.append(_member_peaks(built, scn, samples[i], sensors[i], names, exact_data))
        except EngineFailure as exc:
            out.append(f"{type(exc).__name__}: {exc}")
    return out


def rollout_peaks(scenarios: Sequence[Scenario], settings: Mapping[str, Any] | None = None, nthread: int = 1,
                  channels: Sequence[str] | None = None, chunk_steps: int = CHUNK_STEPS) -> dict:
    """Peaks of many ``mujoco-native`` drops, stepped by ``mujoco.rollout`` on ``nthread`` threads.

    ``settings``: ``mujoco-native`` settings for every member (on top of each scenario's ``[engines]`` table).
    Returns ``{"channels", "value", "time", "dt_used", "error", "method"}``: ``value[i, c]`` is member ``i``'s
    signed largest-magnitude value of channel ``c`` and ``time[i, c]`` its time (``TimeHistory.peak`` of the single
    run, bit for bit: module docstring); ``error[i]`` is "" or why member ``i`` failed (its row NaN; one failing drop
    does not stop the others); ``method[i]`` is ``"rollout"``, ``"rollout-exhaustive"`` (screen check failed, every
    sample evaluated) or ``"single"`` (a prescribed pulse, run by the engine).

    The engine's checks (settings, stability limit, what no engine can represent) run, as ``engine.run`` would, on
    the highest drop of each group of members that share a model: every check grows with the impact velocity alone
    (the compression, the cushion's tangent stiffness, the deceleration), so it covers the group.  A refusal there,
    a curve or viscous cushion, or a bad ``nthread`` / channel raises a one-line :class:`SettingsError`.

    ``chunk_steps``: steps per rollout call (rounded to whole samples); it bounds memory, not the results, which
    are the same for any value (each call continues from the last recorded state).
    """
    ok, why = available()
    if not ok:  # as engine.run says it
        raise EngineFailure(f"{ENGINE} rollout is not available: {why}")
    from mujoco import rollout as mj_rollout

    nthread = _check_nthread(nthread)
    if isinstance(chunk_steps, bool) or not isinstance(chunk_steps, (int, np.integer)) or chunk_steps < 1:
        raise SettingsError(f"{ENGINE} rollout: chunk_steps must be an integer >= 1, got {chunk_steps!r}")
    names = list(channels or CHANNELS)
    unknown = [c for c in names if c not in CHANNELS]
    if unknown:
        raise SettingsError(f"{ENGINE} rollout: unknown channel(s) {unknown}; known: {', '.join(CHANNELS)}")
    scenarios = list(scenarios)
    n = len(scenarios)
    value, when = np.full((n, len(names)), np.nan), np.full((n, len(names)), np.nan)
    used, errors, methods = np.full(n, np.nan), [""] * n, ["rollout"] * n
    engine = _engine()
    groups: dict = {}
    for i, scn in enumerate(scenarios):
        if not isinstance(scn, Scenario):
            raise CrossvalError(f"{ENGINE} rollout: member {i} is a {type(scn).__name__}, not a Scenario")
        supported, why = engine.supports(scn)
        if not supported:  # declared: refused before anything is built, with the engine's own reason
            raise UnsupportedScenario(why)
        if scn.excitation.prescribed:
            methods[i] = "single"
            continue
        groups.setdefault(_model_key(scn, settings), []).append(i)
    # one validated, compiled model per group, on its highest drop
    built: dict[int, _Model] = {}
    for idx in groups.values():
        hardest = max(idx, key=lambda i: scenarios[i].initial_velocity)
        resolved = engine.resolve_settings(scenarios[hardest], dict(settings or {}))
        model = _build(scenarios[hardest], resolved)
        for i in idx:
            built[i] = model
    calls: dict = {}
    for i, model in built.items():
        calls.setdefault(model.signature, []).append(i)
    if calls:
        with mj_rollout.Rollout(nthread=nthread if nthread > 1 else 0) as pool:
            for idx in calls.values():
                first = built[idx[0]]
                datas = [mujoco.MjData(first.model) for _ in range(nthread)]
                exact_data = mujoco.MjData(first.model)
                row = 8 * (mujoco.mj_stateSize(first.model, mujoco.mjtState.mjSTATE_FULLPHYSICS.value)
                           + first.model.nsensordata)  # bytes of one recorded state and its sensors
                per_member = row * (first.n_samples + first.every * max(1, chunk_steps // first.every))
                block = max(nthread, int(BLOCK_BYTES // per_member))
                for b in range(0, len(idx), block):
                    part = idx[b:b + block]
                    results = _roll_block(pool, datas, [(scenarios[i], built[i]) for i in part], names, exact_data,
                                          int(chunk_steps))
                    for i, res in zip(part, results):
                        used[i] = built[i].model.opt.timestep
                        if isinstance(res, str):
                            errors[i] = res
                        else:
                            value[i], when[i], methods[i] = res
    single = [i for i in range(n) if methods[i] == "single"]
    if single:  # a prescribed pulse: the engine's own runs, one failing not stopping the others
        out = one_by_one(engine, [scenarios[i] for i in single], settings, names)
        for row, i in enumerate(single):
            errors[i], used[i] = out["error"][row], out["dt_used"][row]
            value[i], when[i] = out["value"][row], out["time"][row]
    return {"channels": names, "value": value, "time": when, "dt_used": used, "error": errors, "method": methods}


# ---------------------------------------------------------------------------------------------- benchmark
def benchmark_rollout(members: int = 16, scenario_name: str = "hao_chen_2015", repeats: int = 3,
                      single_drops: int = 4, threads: Sequence[int] = (1, 2), out=None) -> dict:
    """Drops per second of the Python loop of single ``mujoco-native`` runs against ``rollout_peaks`` on 1 and 2
    threads, at the engine's defaults, on drop heights spread +-20 % about the scenario's (one shared model).

    The loop is ``engine.run`` per drop (validation, compile, stepping, sampling: what a caller does today) and,
    for reference, the bare loop (the compiled model and the single run's stepping and sampling, no validation).
    Best of ``repeats`` (timings on a shared machine only get slower).  The rollout's peaks are checked against
    the loop's (largest relative difference printed) and between thread counts (identical or not).
    """
    from ... import scenario as scenario_mod
    from .chain import _simulate

    base = scenario_mod.load(scenario_name)
    rng = np.random.default_rng(0)
    heights = base.drop.height * rng.uniform(0.8, 1.2, members)
    scenarios = [base.with_overrides({"drop.height": float(h)}) for h in heights]
    engine = _engine()
    settings = engine.resolve_settings(base)
    loop, bare, rolled = [], [], {n: [] for n in threads}
    peaks_loop = []
    rollout_peaks(scenarios[:1], nthread=1)  # warm-up: imports, calibration caches
    for _ in range(repeats):
        start = time.perf_counter()
        runs = [engine.run(s) for s in scenarios[:single_drops]]
        loop.append((time.perf_counter() - start) / single_drops)
        peaks_loop = [[r.peak(c).value for c in CHANNELS] for r in runs]
        start = time.perf_counter()
        for s in scenarios[:single_drops]:
            _simulate(s, settings, _compile(drop_spec(s, settings, cushion="native")), engine=ENGINE)
        bare.append((time.perf_counter() - start) / single_drops)
        results = {}
        for n in threads:
            start = time.perf_counter()
            results[n] = rollout_peaks(scenarios, nthread=n)
            rolled[n].append((time.perf_counter() - start) / members)
    first = results[threads[0]]
    diff = np.abs(first["value"][:single_drops] - np.array(peaks_loop)) / np.abs(np.array(peaks_loop))
    figures = {"members": members, "steps": int(round(base.drop.duration / step_plan(base, settings)[0])),
               "loop_drops_per_s": 1.0 / min(loop), "bare_loop_drops_per_s": 1.0 / min(bare),
               "max_rel_diff_vs_loop": float(np.max(diff)),
               "threads_identical": all(np.array_equal(results[n]["value"], first["value"])
                                        and np.array_equal(results[n]["time"], first["time"]) for n in threads),
               "errors": sum(bool(e) for e in first["error"])}
    for n in threads:
        figures[f"rollout_{n}_drops_per_s"] = 1.0 / min(rolled[n])
        figures[f"ratio_{n}"] = figures[f"rollout_{n}_drops_per_s"] / figures["loop_drops_per_s"]
        figures[f"ratio_{n}_vs_bare"] = figures[f"rollout_{n}_drops_per_s"] / figures["bare_loop_drops_per_s"]
    if out is not None:
        print(f"batched mujoco-native (mujoco.rollout) benchmark: {scenario_name}, {settings['links']} links, "
              f"{figures['steps']} steps per drop, {members} members (heights +-20 %), best of {repeats}", file=out)
        print(f"  loop of engine.run ({single_drops} drops)  {figures['loop_drops_per_s']:8.2f} drops/s", file=out)
        print(f"  bare loop (no validation)      {figures['bare_loop_drops_per_s']:8.2f} drops/s", file=out)
        for n in threads:
            print(f"  rollout, {n} thread{'s' if n > 1 else ' '}            {figures[f'rollout_{n}_drops_per_s']:8.2f}"
                  f" drops/s: {figures[f'ratio_{n}']:.2f}x the loop, {figures[f'ratio_{n}_vs_bare']:.2f}x the bare "
                  "loop", file=out)
        print(f"  peaks vs the loop: max relative difference {figures['max_rel_diff_vs_loop']:.1e}; "
              f"thread counts {'identical' if figures['threads_identical'] else 'DIFFER'}; "
              f"{figures['errors']} failed members", file=out)
    return figures


__all__ = ["CHANNELS", "SCREEN_MARGIN", "available", "benchmark_rollout", "rollout_peaks"]
