"""Settings every test shares: the lattice disk cache goes to a temporary directory.

Set before collection (some test modules plan at import time), so that no test reads or
writes the user's cache (``~/.cache/vfopt``) and every run starts with an empty one.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import pytest

_CACHE_ENV = "VFOPT_CACHE_DIR"


def pytest_configure(config: pytest.Config) -> None:
    directory = tempfile.mkdtemp(prefix="vfopt-test-cache-")
    config.stash[_cache_key] = (directory, os.environ.get(_CACHE_ENV))
    os.environ[_CACHE_ENV] = directory


def pytest_unconfigure(config: pytest.Config) -> None:
    directory, before = config.stash.get(_cache_key, (None, None))
    if directory is None:
        return
    shutil.rmtree(directory, ignore_errors=True)
    if before is None:
        os.environ.pop(_CACHE_ENV, None)
    else:
        os.environ[_CACHE_ENV] = before


_cache_key = pytest.StashKey[tuple[str, "str | None"]]()
