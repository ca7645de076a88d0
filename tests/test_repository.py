"""The repository as a whole: it documents itself (no file points outside it) and lints clean."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: What points outside the repository: the specification files and folders a user of the
#: package does not have.
OUTSIDE = re.compile(r"\.\./shared|\bshared/(paper|CONVENTIONS|DESIGN|REFERENCE)"
                     r"|\b(CONVENTIONS|DESIGN|REFERENCE)\.md")
#: Tests may read optional real data beside the checkout (and skip without it).
TESTS_MAY_READ = "../shared/data"

SKIP_DIRS = {".git", ".venv", "build", "dist", "out", "__pycache__", ".pytest_cache",
             ".ruff_cache"}
BINARY = {".png", ".avi", ".cine", ".npz", ".tif", ".bmp", ".jpg"}


def _files() -> list[Path]:
    """The tracked files (git), or every file outside build and cache folders."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout.decode()
        files = [ROOT / f for f in out.split("\0") if f]
    except (OSError, subprocess.CalledProcessError):
        files = [p for p in ROOT.rglob("*") if p.is_file()
                 and not SKIP_DIRS.intersection(p.relative_to(ROOT).parts)
                 and not any(part.endswith(".egg-info") for part in p.parts)]
    return [f for f in files if f.is_file() and f.suffix.lower() not in BINARY]


def test_no_file_points_outside_the_repository():
    found = []
    for f in _files():
        rel = f.relative_to(ROOT)
        for n, line in enumerate(f.read_text(encoding="utf-8", errors="replace").splitlines(),
                                 1):
            if rel.parts[0] == "tests":
                line = line.replace(TESTS_MAY_READ, "")
            if OUTSIDE.search(line):
                found.append(f"{rel}:{n}: {line.strip()[:90]}")
    assert not found, "\n".join(found)


def test_the_docs_the_readme_links_exist():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    targets = set(re.findall(r"\]\(((?:docs/|CHANGELOG)[^)#\s]*)", readme))
    assert {"docs/conventions.md", "docs/architecture.md", "docs/reference.md"} <= targets
    missing = sorted(t for t in targets if not (ROOT / t).is_file())
    assert not missing


def test_lint():
    beside = Path(sys.executable).parent / "ruff"  # the environment's own, even if not on PATH
    ruff = str(beside) if beside.is_file() else shutil.which("ruff")
    if ruff is None:
        assert not os.environ.get("CI"), "ruff is missing in CI (pip install '.[test]')"
        pytest.skip("ruff is not installed (pip install '.[test]')")
    r = subprocess.run([ruff, "check", "--no-cache", str(ROOT)], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-3000:]
