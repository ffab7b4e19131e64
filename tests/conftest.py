"""Shared pytest fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The folder of small test fixtures (copied real files, with PROVENANCE.md)."""
    return DATA


def pytest_configure(config: pytest.Config) -> None:
    """Compiled casadi functions (ioc) go to pytest's cache folder, not the user's ~/.cache:
    built once (about 2 s per model variant) and reused across runs of the suite."""
    import os

    cache = getattr(config, "cache", None)  # None with -p no:cacheprovider
    if not os.environ.get("ARMCAP_CACHE_DIR") and cache is not None:
        os.environ["ARMCAP_CACHE_DIR"] = str(cache.mkdir("armcap-casadi"))
