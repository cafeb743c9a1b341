"""Which code made a result: recorded beside every generated file and run record.

`code_revision()` gives the git commit of the checkout the package is imported from, with a dirty flag (any
tracked or untracked file changed under the code paths: src, recipes, scripts, benchmarks, pyproject.toml, except
their results and data folders), and always the package version and a sha256 over the package's own source files, so an install outside a checkout (a wheel) is identified too."""

from __future__ import annotations

import functools
import hashlib
import subprocess
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
CODE_PATHS = ("src", "recipes", "scripts", "benchmarks", "pyproject.toml")  # a change here makes a result "dirty"
RESULT_PATHS = ("benchmarks/results", "recipes/*/results", "recipes/*/data")  # records and data, not code


@functools.lru_cache(maxsize=1)
def source_sha256() -> str:
    """sha256 over the relative path and bytes of every .py and .json file of the installed package."""
    digest = hashlib.sha256()
    for path in sorted(p for p in PACKAGE_DIR.rglob("*") if p.suffix in (".py", ".json") and p.is_file()):
        digest.update(str(path.relative_to(PACKAGE_DIR)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _git(*args, where: Path = PACKAGE_DIR) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(where), *args], capture_output=True, text=True, timeout=10,
                             check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def code_revision() -> dict:
    """{"git_commit": sha or None, "dirty": bool or None, "package_version", "source_sha256"}."""
    from lerobot_fork import __version__

    commit = _git("rev-parse", "HEAD")
    dirty = None if commit is None else code_changed(PACKAGE_DIR.parents[1])
    return {"git_commit": commit, "dirty": dirty, "package_version": __version__, "source_sha256": source_sha256()}


def code_changed(root: Path) -> bool | None:
    """Whether the checkout at `root` has a changed or untracked file under CODE_PATHS, results and data
    folders (RESULT_PATHS) aside: a record appended to a results file is not a change of code. None: no git."""
    code = [p for p in CODE_PATHS if (Path(root) / p).exists()]
    skip = [f":(glob,exclude){p}/**" for p in RESULT_PATHS]
    status = _git("status", "--porcelain", "--untracked-files=normal", "--", *code, *skip, where=Path(root))
    return bool(status) if status is not None else None


ENVIRONMENT_PACKAGES = ("numpy", "scipy", "numba", "torch", "mujoco", "robosuite", "lerobot", "h5py")


@functools.lru_cache(maxsize=1)
def environment() -> dict:
    """{"python", "machine", "cpu", "packages": {name: version or None}}: what else decides a number here.
    MuJoCo's physics differs between releases and CPUs in the last digits (3.3.6 vs 3.3.7: 1e-12 in a generated
    file's actions), and contact-rich attempts amplify that, so a regenerated file is byte-identical only on
    the same machine and packages; records name both."""
    import importlib.metadata
    import platform

    packages = {}
    for name in ENVIRONMENT_PACKAGES:
        try:
            packages[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            packages[name] = None
    return {"python": platform.python_version(), "machine": platform.machine(), "cpu": _cpu_model(),
            "packages": packages}


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or None
