"""Which code made a result: recorded beside every generated file and run record.

`code_revision()` gives the git commit of the checkout the package is imported from, with a dirty flag (any
tracked or untracked file changed under the code paths: src, recipes, scripts, benchmarks, pyproject.toml), and always the package version and a sha256 over the
package's own source files, so an install outside a checkout (a wheel) is identified too."""

from __future__ import annotations

import functools
import hashlib
import subprocess
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
CODE_PATHS = ("src", "recipes", "scripts", "benchmarks", "pyproject.toml")  # a change here makes a result "dirty"


@functools.lru_cache(maxsize=1)
def source_sha256() -> str:
    """sha256 over the relative path and bytes of every .py and .json file of the installed package."""
    digest = hashlib.sha256()
    for path in sorted(p for p in PACKAGE_DIR.rglob("*") if p.suffix in (".py", ".json") and p.is_file()):
        digest.update(str(path.relative_to(PACKAGE_DIR)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _git(*args) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(PACKAGE_DIR), *args], capture_output=True, text=True, timeout=10,
                             check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def code_revision() -> dict:
    """{"git_commit": sha or None, "dirty": bool or None, "package_version", "source_sha256"}."""
    from lerobot_fork import __version__

    commit = _git("rev-parse", "HEAD")
    dirty = None
    if commit is not None:
        root = PACKAGE_DIR.parents[1]
        code = [str(root / p) for p in CODE_PATHS if (root / p).exists()]
        status = _git("status", "--porcelain", "--untracked-files=normal", "--", *code)
        dirty = bool(status) if status is not None else None
    return {"git_commit": commit, "dirty": dirty, "package_version": __version__, "source_sha256": source_sha256()}
