"""The README's and the book's runnable Python blocks run as written (docs/src/design/examples.md):
each page's blocks in order in one namespace, from the repository root. A block that imports
torch or stable_baselines3 is skipped where that package is not installed; Stable-Baselines3's
`learn` is capped at WORKBENCH_MAX_STEPS steps (20,000 unless set), as the binary caps its own
training budgets."""

from __future__ import annotations

import ast
import importlib.util
import os
import re
from pathlib import Path

import pytest

from conftest import REPO

FENCE = re.compile(r"^(\s*)```(\S*)(.*)$")
OPTIONAL = ("torch", "stable_baselines3")


def _pages() -> list[Path]:
    pages = [REPO / "README.md"]
    for path in sorted((REPO / "docs" / "src").rglob("*.md")):
        if not any(p.is_symlink() for p in path.relative_to(REPO).parents if p != Path(".")):
            pages.append(path)
    return pages


def _blocks(path: Path) -> list[tuple[int, list[str], str]]:
    """(line, info words, text) of every fenced block."""
    out, current = [], None
    for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        m = FENCE.match(line)
        if current is None:
            if m:
                current = (i, [m.group(2), *m.group(3).split()], len(m.group(1)), [])
        elif m and not m.group(2) and not m.group(3).strip():
            out.append((current[0], current[1], "\n".join(current[3]) + "\n"))
            current = None
        else:
            indent = current[2]
            current[3].append(line[indent:] if line[:indent].strip() == "" else line)
    return out


def _runnable_python() -> dict[str, list[tuple[int, str]]]:
    pages: dict[str, list[tuple[int, str]]] = {}
    for path in _pages():
        for line, info, text in _blocks(path):
            if info[0] == "python" and "runnable" in info[1:]:
                pages.setdefault(str(path.relative_to(REPO)), []).append((line, text))
    return pages


PAGES = _runnable_python()


def test_the_pages_have_runnable_python_blocks():
    assert "README.md" in PAGES and "docs/src/guide/python.md" in PAGES, sorted(PAGES)


def _imports(text: str) -> set[str]:
    """The top-level modules a block imports."""
    names = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_imports_are_read_from_any_position():
    assert _imports("import json, numpy as np, torch\nfrom safetensors.torch import load_file\n") == {
        "json",
        "numpy",
        "torch",
        "safetensors",
    }


def _cap_sb3_learn(monkeypatch):
    """Every SB3 algorithm's `learn` goes through `BaseAlgorithm._setup_learn` with its
    budget: the cap goes there."""
    from stable_baselines3.common.base_class import BaseAlgorithm

    cap = int(os.environ.get("WORKBENCH_MAX_STEPS", "20000"))
    setup = BaseAlgorithm._setup_learn

    def capped(self, total_timesteps, *args, **kwargs):
        return setup(self, min(int(total_timesteps), cap), *args, **kwargs)

    monkeypatch.setattr(BaseAlgorithm, "_setup_learn", capped)


@pytest.mark.parametrize("page", sorted(PAGES))
def test_runnable_python_blocks_run_as_written(page, monkeypatch, capsys):
    namespace: dict = {"__name__": "__docs__"}
    ran = 0
    for line, text in PAGES[page]:
        missing = [m for m in OPTIONAL if m in _imports(text) and importlib.util.find_spec(m) is None]
        if missing:
            print(f"{page}:{line}: skipped, {', '.join(missing)} not installed")
            continue
        if "stable_baselines3" in _imports(text):
            _cap_sb3_learn(monkeypatch)
        try:
            exec(compile(text, f"{page}:{line}", "exec"), namespace)
        except Exception as e:  # noqa: BLE001 - the page and line are what a reader needs
            raise AssertionError(f"{page}:{line} failed: {e!r}\n{text}") from e
        ran += 1
    if ran == 0:
        pytest.skip(f"{page}: every runnable block needs a package that is not installed")
