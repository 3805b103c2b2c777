"""Shared test fixtures: where `../shared` lives (read-only data and reference vectors)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("CUVO_SHARED", REPO_ROOT.parent / "shared"))


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """The read-only `shared/` folder (data + reference vectors). Tests never write into it."""
    if not SHARED.is_dir():
        raise RuntimeError(f"shared data folder not found at {SHARED}; set CUVO_SHARED")
    return SHARED


def pytest_configure(config):
    # `make test` runs two xdist workers on a 2-core machine: one intra-op thread each avoids OpenMP
    # oversubscription (2 threads per worker were 3-5x slower here).
    if os.environ.get("PYTEST_XDIST_WORKER"):
        import torch

        torch.set_num_threads(1)


@pytest.fixture
def one_thread():
    """One torch intra-op thread for the test, restored afterwards (OpenMP barriers cost up to 10x when two
    test processes share 2 cores)."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)
