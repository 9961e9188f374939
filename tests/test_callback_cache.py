"""Where the compiled cushion callback is built and loaded from (issue 24): only a folder this user owns, that no one
else can write and no one else can reach into; a relative XDG_CACHE_HOME is ignored (the XDG spec); anywhere else a
private temporary folder of this process; and when it cannot be built, the reason is named."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from crossval.engines.mujoco import common
from crossval.io import safe_folder

pytestmark = pytest.mark.skipif(common.mujoco is None, reason="mujoco is not installed")
needs_cc = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                              reason="no C compiler: the compiled callback is not built")


def _fresh(monkeypatch):
    monkeypatch.setattr(common, "_C_CALLBACK", [])


def test_a_relative_xdg_cache_home_is_ignored(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    folder = common._cache_folder()
    assert folder == tmp_path / "home" / ".cache" / "crossval"
    assert not (tmp_path / "relative").exists()


def test_a_cache_under_a_folder_others_can_write_is_not_used(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)  # writable by everyone, not sticky: anyone could replace crossval/ under it
    monkeypatch.setenv("XDG_CACHE_HOME", str(shared))
    assert common._cache_folder() is None
    os.chmod(shared, 0o1777)  # sticky, as /tmp: no one else can rename or replace this user's entries
    assert common._cache_folder() == shared / "crossval"


def test_a_cache_that_links_into_a_folder_others_can_write_is_not_used(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    open_ = tmp_path / "open"
    open_.mkdir()
    os.chmod(open_, 0o777)  # anyone could replace what lies in it
    (open_ / "target").mkdir()
    (tmp_path / "crossval").symlink_to(open_ / "target")  # the cache folder is a link into it
    assert common._cache_folder() is None


@pytest.mark.skipif(os.getuid() != 0, reason="making a folder another user owns needs root")
def test_a_cache_folder_another_user_owns_is_not_used(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    folder = tmp_path / "crossval"
    folder.mkdir(mode=0o700)
    os.chown(folder, 65534, 65534)  # nobody
    assert common._cache_folder() is None


@needs_cc
def test_an_untrusted_cache_builds_in_a_private_folder(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)
    monkeypatch.setenv("XDG_CACHE_HOME", str(shared))
    _fresh(monkeypatch)
    assert common._c_callback() is not None
    library = Path(common._library_path())
    assert shared not in library.parents and safe_folder(library.parent)
    assert not list((shared / "crossval").glob("*.so"))  # nothing built where others could replace it


def test_without_a_compiler_the_reason_is_named(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler")
    monkeypatch.setenv("PATH", str(tmp_path))  # neither cc nor gcc
    _fresh(monkeypatch)
    assert common._c_callback() is None
    assert "no C compiler on PATH" in common.c_callback_unavailable()
    from crossval import engines, scenario
    from crossval.errors import SettingsError

    with pytest.raises(SettingsError, match=r"'c' cannot be used here: no C compiler on PATH"):
        engines.get("mujoco").run(scenario.load("hao_chen_2015"), {"callback": "c", "links": 4})
