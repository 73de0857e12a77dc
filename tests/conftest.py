"""Test-session settings: the derivation cache lives in a temporary folder, never the user's."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session", autouse=True)
def _private_cache(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MODELGEN_CACHE_DIR", str(tmp_path_factory.mktemp("modelgen-cache")))
        yield
