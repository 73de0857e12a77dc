"""Test-session settings: the derivation cache and the key that authenticates it live in
temporary folders of the session, never the user's; the markers (pyproject.toml) that decide a
skip: ``needs_cc`` where there is no C compiler. ``slow``, ``pinocchio`` and ``latex`` only
select (``pytest -m "not slow"``); a test that needs Pinocchio or pdflatex skips itself where
they are absent."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    from modelgen.compile import compiler

    if compiler() is None:
        skip = pytest.mark.skip(reason="no C compiler (cc/gcc) on PATH")
        for item in items:
            if item.get_closest_marker("needs_cc"):
                item.add_marker(skip)


@pytest.fixture
def fresh(tmp_path, monkeypatch):
    """A private cache folder for one test (``MODELGEN_CACHE_DIR``), and the once-only
    warnings reset; returns the folder (not yet created)."""
    from modelgen import cache

    folder = tmp_path / "cache"
    monkeypatch.setenv("MODELGEN_CACHE_DIR", str(folder))
    monkeypatch.setattr(cache, "_warned", set())
    return folder


@pytest.fixture(scope="session", autouse=True)
def _private_cache(tmp_path_factory):
    """The session's cache folder and cache key file (``MODELGEN_CACHE_KEY``: created on first
    use in a private folder of the session), inherited by the processes tests start."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MODELGEN_CACHE_DIR", str(tmp_path_factory.mktemp("modelgen-cache")))
        key_folder = tmp_path_factory.mktemp("modelgen-key")
        key_folder.chmod(0o700)
        mp.setenv("MODELGEN_CACHE_KEY", str(key_folder / "cache-key"))
        yield


@pytest.fixture(scope="session")
def adam_model(_private_cache):
    """ADAM (``arms/adam.yaml``) derived once per session, without the cache: the construction
    itself, shared by every test that only reads the model."""
    import modelgen
    from modelgen.model import catalogue

    return modelgen.derive(catalogue.adam(), use_cache=False)


@pytest.fixture(scope="session")
def planar_model(_private_cache):
    """The planar two-link arm of the catalogue (default parameters) derived once per session,
    without the cache."""
    import modelgen
    from modelgen.model import catalogue

    return modelgen.derive(catalogue.planar_two_link(), use_cache=False)


@pytest.fixture(scope="session")
def adam_pipeline(_private_cache):
    """ADAM's pipeline (``build_pipeline("arms/adam.yaml")``: model, constraint, decomposition,
    control law) built once per session, for tests that only read it."""
    from modelgen.model.catalogue import ARMS_DIR
    from modelgen.pipeline import build_pipeline

    return build_pipeline(ARMS_DIR / "adam.yaml")
