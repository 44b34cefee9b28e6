"""Shared fixtures: the repository root as the working directory (experiments/ and the shipped
runs are found relative to it, as by the `workbench` binary) and the built binary itself."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
EXPERIMENTS = [
    "static_circle",
    "static_rect",
    "static_circle_noisy_position",
    "static_circle_inflated",
    "moving_stochastic",
    "moving_deterministic",
]


@pytest.fixture(autouse=True)
def _repo_cwd(monkeypatch):
    monkeypatch.chdir(REPO)


def _binary() -> Path:
    if "WORKBENCH_BIN" in os.environ:
        return Path(os.environ["WORKBENCH_BIN"])
    target = Path(os.environ.get("CARGO_TARGET_DIR", Path.home() / ".cache" / "workbench-target"))
    return target / "release" / "workbench"


@pytest.fixture(scope="session")
def workbench():
    """Runs the built `workbench` binary from the repository root; returns the completed process."""
    binary = _binary()
    assert binary.is_file(), f"{binary} missing: `cargo build --release` first (or set WORKBENCH_BIN)"

    def run(*args: str, check: bool = True) -> subprocess.CompletedProcess:
        p = subprocess.run(
            [str(binary), "-q", *args], cwd=REPO, capture_output=True, text=True, timeout=600
        )
        if check and p.returncode != 0:
            raise AssertionError(f"workbench {' '.join(args)} exited {p.returncode}:\n{p.stderr}")
        return p

    return run


def same(a, b) -> bool:
    """Gymnasium's data equivalence, exact: same types, shapes, dtypes and values."""
    from gymnasium.utils.env_checker import data_equivalence

    return data_equivalence(a, b, exact=True)
