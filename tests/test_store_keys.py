"""Result stores are keyed by what computed a result (issue 24, "stale results returned as fresh"): the content of
the resolved scenario (after ``extends``, with the files it reads), the engine, its resolved settings, the versions.
An edited scenario or curve file runs again; an unchanged rerun comes from the store; an older crossval's records
are ignored, never trusted."""

import json
import re
import shutil

import pytest

from conftest import cli
from crossval import scenario
from crossval.studies import sweeps
from crossval.studies.sweeps import SweepCase

#: a cheap fem, as the other store tests use
CHEAP = ["--opt", "n_elements=4", "--opt", "dt=4e-5"]


def _user_scenario(tmp_path, name="my_drop"):
    """The shipped baseline copied into a user's folder under another name."""
    path = tmp_path / f"{name}.toml"
    text = (scenario.MODELS_DIR / "hao_chen_2015.toml").read_text()
    path.write_text(text.replace('name = "hao_chen_2015"', f'name = "{name}"'))
    return path


def _set(path, old, new):
    text = path.read_text()
    assert text.count(old) == 1, old
    path.write_text(text.replace(old, new))


def _sweep(path, *extra):
    proc = cli("sweep", str(path), "--grid", "drop.height=0.5,1.0", *CHEAP, "--workers", "1", "--no-progress", *extra)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    counts = re.search(r"ran (\d+), from the store (\d+),", proc.stdout)
    stresses = [float(v) for v in re.findall(r"root stress +([0-9.]+) MPa", proc.stdout)]
    assert counts and len(stresses) == 2, proc.stdout
    return (int(counts[1]), int(counts[2])), stresses, proc


def test_an_edited_tip_mass_runs_again_and_an_unchanged_rerun_comes_from_the_store(tmp_path):
    path, store = _user_scenario(tmp_path), tmp_path / "st.jsonl"
    counts, light, _ = _sweep(path, "--store", str(store))
    assert counts == (2, 0)
    assert _sweep(path, "--store", str(store))[:2] == ((0, 2), light)  # unchanged: from the store

    _set(path, "tip_mass = 0.02 ", "tip_mass = 0.04 ")
    counts, heavy, _ = _sweep(path, "--store", str(store))
    assert counts == (2, 0)  # recomputed, not the stale 0.02 kg records
    assert heavy == _sweep(path)[1]  # what a fresh run without the store gives
    for before, after in zip(light, heavy):  # twice the tip mass: a clearly higher root stress
        assert after > 1.2 * before
    assert _sweep(path, "--store", str(store))[:2] == ((0, 2), heavy)

    _set(path, "tip_mass = 0.04 ", "tip_mass = 0.02 ")  # back: the first records are that content's again
    assert _sweep(path, "--store", str(store))[:2] == ((0, 2), light)
    assert len(store.read_text().splitlines()) == 4


def test_what_does_not_change_a_drop_keeps_the_key_and_extends_is_followed(tmp_path):
    parent = _user_scenario(tmp_path, "parent")
    child = tmp_path / "child.toml"
    child.write_text('extends = "parent.toml"\nname = "child"\n\n[drop]\nheight = 0.8\n')
    cases = [SweepCase(str(child), {"drop.height": 0.5}, "fem", {"n_elements": 4}),
             SweepCase(str(child), {"drop.height": 0.5}, "fem", {"n_elements": 6})]
    first = sweeps.store_keys(cases)
    assert len(set(first)) == 2 and first == sweeps.store_keys(cases)  # deterministic, settings in the key
    _set(parent, 'description = "', 'description = "edited: ')  # describes the file, computes nothing
    assert sweeps.store_keys(cases) == first
    _set(parent, "youngs_modulus = 2.0e11", "youngs_modulus = 2.1e11")  # the parent's content is the child's
    assert set(sweeps.store_keys(cases)).isdisjoint(first)
    # the scenario's [engines.fem] table is part of the engine's resolved settings
    plain = [SweepCase(str(child), {"drop.height": 0.5}, "fem")]
    keys = sweeps.store_keys(plain)
    child.write_text(child.read_text() + "\n[engines.fem]\nn_elements = 6\n")
    assert sweeps.store_keys(plain) != keys


def test_an_edited_cushion_curve_file_runs_again(tmp_path):
    for name in ("tabulated_cushion.toml", "eps_foam_pad.csv"):
        shutil.copy(scenario.MODELS_DIR / name, tmp_path / name)
    path, curve, store = tmp_path / "tabulated_cushion.toml", tmp_path / "eps_foam_pad.csv", tmp_path / "st.jsonl"
    counts, soft, _ = _sweep(path, "--store", str(store))
    assert counts == (2, 0)
    assert _sweep(path, "--store", str(store))[:2] == ((0, 2), soft)
    named = [SweepCase(str(_user_scenario(tmp_path)), {"cushion.curve": str(curve), "cushion.contact": "unilateral"})]
    named_key = sweeps.store_keys(named)  # a curve named by an override, not by the file

    rows = []
    for line in curve.read_text().splitlines():  # the same foam, its forces 1.5 times higher
        cells = line.split("#", 1)[0].split(",")
        try:
            rows.append(f"{float(cells[0])!r},{1.5 * float(cells[1])!r}")
        except (ValueError, IndexError):
            rows.append(line)  # header and comments
    curve.write_text("\n".join(rows) + "\n")
    assert sweeps.store_keys(named) != named_key
    counts, stiff, _ = _sweep(path, "--store", str(store))
    assert counts == (2, 0)  # the scenario file is unchanged; the curve it reads is not
    assert stiff == _sweep(path)[1]
    # 0.5 m: the pad stays below densification, and its stiffer foam decelerates harder (37.4 -> 53.5 MPa);
    # 1.0 m: the original pad bottoms out into densification, the stiffer plateau absorbs the drop before (217 -> 117)
    assert stiff[0] > 1.2 * soft[0] and stiff[1] < 0.8 * soft[1]
    assert _sweep(path, "--store", str(store))[:2] == ((0, 2), stiff)


@pytest.mark.parametrize("old", [
    lambda r: {k: v for k, v in r.items() if k != "key"},  # an older crossval's record: no key
    lambda r: {**r, "key": "0" * 32},  # a key of other content
], ids=["no-key", "other-key"])
def test_old_or_foreign_records_are_not_trusted(tmp_path, old):
    path, store = _user_scenario(tmp_path), tmp_path / "st.jsonl"
    _, light, _ = _sweep(path, "--store", str(store))
    records = [old(json.loads(line)) for line in store.read_text().splitlines()]
    for record in records:  # what the old bug left behind: another tip mass's numbers under this case
        record["peaks"]["root_stress"][0] *= 0.5
    store.write_text("".join(json.dumps(r) + "\n" for r in records))
    counts, again, proc = _sweep(path, "--store", str(store))
    assert counts == (2, 0) and again == light
    assert "2 stored case(s) of this sweep are out of date" in proc.stderr
    assert _sweep(path, "--store", str(store))[:2] == ((0, 2), light)


def _reliability(path, tmp_path, store):
    proc = cli("reliability", str(path), "--samples", "24", "--uncertain", str(tmp_path / "unc.toml"), "--method",
               "monte-carlo", "--seed", "3", *CHEAP, "--store", str(store), "--json", "--no-progress")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    return result["ran"], result["resumed"]


def _peaks(store, study_ids):
    records = [json.loads(line) for line in store.read_text().splitlines()]
    return {tuple(r["x"]): r["peak"] for r in records if r["study"] in study_ids}


def test_the_reliability_store_is_keyed_by_content(tmp_path):
    path, store = _user_scenario(tmp_path), tmp_path / "samples.jsonl"
    (tmp_path / "unc.toml").write_text('[uncertain]\n"drop.height" = { dist = "norm", loc = 0.8, scale = 0.1 }\n')
    assert _reliability(path, tmp_path, store) == (24, 0)
    assert _reliability(path, tmp_path, store) == (0, 24)  # unchanged: from the store
    studies = {json.loads(line)["study"] for line in store.read_text().splitlines()}
    assert len(studies) == 1

    _set(path, "tip_mass = 0.02 ", "tip_mass = 0.04 ")
    assert _reliability(path, tmp_path, store) == (24, 0)  # recomputed
    heavy_study = {json.loads(line)["study"] for line in store.read_text().splitlines()} - studies
    light, heavy = _peaks(store, studies), _peaks(store, heavy_study)
    assert set(light) == set(heavy) and len(light) == 24  # the same samples, seed 3
    assert all(heavy[x] > 1.2 * light[x] for x in light)
    assert _reliability(path, tmp_path, store) == (0, 24)

    # an older crossval's samples (a study key of another form) are ignored, not trusted
    old = tmp_path / "old.jsonl"
    old.write_text("".join(json.dumps({**json.loads(line), "study": "0123456789abcdef"}) + "\n"
                           for line in store.read_text().splitlines()) + '{"study": "torn\n')
    assert _reliability(path, tmp_path, old) == (24, 0)
