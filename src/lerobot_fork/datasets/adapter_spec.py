"""Declarative adapter specs: which RoboMimic HDF5 keys fill which LeRobot features, the success rule, the task.

A spec is a JSON file, one per source family, kept in the repository's top-level `adapters/` folder
(see adapters/README.md for the schema). `load_adapter_spec` takes a family name or a path.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from lerobot_fork.errors import ForkError

SPEC_FORMAT = "lerobot_fork.adapter/1"
SUCCESS_RULES = ("return_positive", "mask", "all_success")
PAIRING_RULES = ("same_init_state",)

_REQUIRED = {
    "format": str,
    "family": str,
    "task": str,
    "fps": int,
    "state_keys": list,
    "action_key": str,
    "success": dict,
}
_OPTIONAL = {
    "description": (str, ""),
    "robot_type": ((str, type(None)), None),
    "environment_state_keys": (list, []),
    "reward_key": (str, "rewards"),
    "done_key": (str, "dones"),
    "cameras": (dict, {}),
    "dims": (dict, {}),
    "column_names": (dict, {}),
    "pairing": ((dict, type(None)), None),
    "quaternions": (dict, {}),  # source key -> start columns of its 4-column quaternion blocks
    "discrete_actions": (dict, {}),  # action key -> its columns that are discrete commands (a gripper)
}


@dataclass(frozen=True)
class AdapterSpec:
    """One source family's mapping from HDF5 keys to LeRobot features."""

    family: str  # name of the family, e.g. "robomimic_can_paired"
    task: str  # task string stored with every frame
    fps: int  # frames per second of the source (RoboMimic: 20)
    state_keys: tuple[str, ...]  # obs/<key> concatenated into observation.state, in this order
    environment_state_keys: tuple[str, ...]  # obs/<key> concatenated into observation.environment_state
    action_key: str  # demo-level dataset holding the actions [T, A]
    reward_key: str  # demo-level dataset holding the rewards [T]
    done_key: str  # demo-level dataset holding the dones [T]
    cameras: dict[str, str]  # obs/<key> -> camera name, stored as observation.images.<name>
    dims: dict[str, int]  # expected number of columns per source key (dimension check)
    column_names: dict[str, tuple[str, ...]]  # optional per-column names for a source key
    success_rule: str  # "return_positive" | "mask" | "all_success"
    success_mask: str | None  # mask name holding the successes when success_rule == "mask"
    pairing_rule: str | None  # "same_init_state" or None (no pairs inferred)
    pairing_atol: float  # max |difference| of two initial states that count as the same
    robot_type: str | None = None
    description: str = ""
    path: Path | None = None  # the file the spec was read from
    quaternions: dict[str, tuple[int, ...]] = None  # source key -> start columns of 4-column quaternion blocks
    discrete_actions: dict[str, tuple[int, ...]] = None  # action key -> discrete command columns


def adapter_dirs() -> list[Path]:
    """Folders searched for `<family>.json`: the packaged copy (non-editable install), then the checkout."""
    dirs = []
    packaged = resources.files("lerobot_fork") / "adapters"
    if packaged.is_dir():
        dirs.append(Path(str(packaged)))
    checkout = Path(__file__).resolve().parents[3] / "adapters"
    if checkout.is_dir():
        dirs.append(checkout)
    return dirs


def available_adapters() -> list[str]:
    """Family names that `load_adapter_spec` finds by name."""
    return sorted({p.stem for d in adapter_dirs() for p in d.glob("*.json")})


def load_adapter_spec(adapter: str | Path) -> AdapterSpec:
    """Load and validate a spec given a family name ("robomimic_can_paired") or a path to a JSON file."""
    path = _resolve(adapter)
    try:
        raw = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ForkError(f"cannot read adapter spec: {err}", file=path) from err
    return parse_adapter_spec(raw, path=path)


def parse_adapter_spec(raw: dict, *, path: Path | None = None) -> AdapterSpec:
    """Validate a spec already parsed from JSON. Unknown keys are refused (they are usually typos)."""
    where = path if path is not None else "<adapter spec>"
    if not isinstance(raw, dict):
        raise ForkError("adapter spec must be a JSON object", file=where)
    unknown = set(raw) - set(_REQUIRED) - set(_OPTIONAL)
    if unknown:
        raise ForkError(f"unknown keys {sorted(unknown)}", file=where)
    values = {}
    for key, kind in _REQUIRED.items():
        if key not in raw:
            raise ForkError("missing required key", file=where, key=key)
        values[key] = _typed(raw[key], kind, where, key)
    for key, (kind, default) in _OPTIONAL.items():
        values[key] = _typed(raw[key], kind, where, key) if key in raw else default

    if values["format"] != SPEC_FORMAT:
        raise ForkError(
            f"format must be {SPEC_FORMAT!r}, found {values['format']!r}", file=where, key="format"
        )
    if values["fps"] <= 0:
        raise ForkError("fps must be positive", file=where, key="fps")
    for key in ("state_keys", "environment_state_keys"):
        _check_names(values[key], where, key)
    if not values["state_keys"]:
        raise ForkError("at least one state key is needed", file=where, key="state_keys")
    for source, name in values["cameras"].items():
        if not isinstance(name, str) or not name or "/" in name or "." in name:
            raise ForkError(
                f"camera name must be a plain string, found {name!r}", file=where, key=f"cameras.{source}"
            )
    for source, dim in values["dims"].items():
        if isinstance(dim, bool) or not isinstance(dim, int) or dim <= 0:
            raise ForkError(
                f"dimension must be a positive integer, found {dim!r}", file=where, key=f"dims.{source}"
            )
    column_names = {}
    for source, names in values["column_names"].items():
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise ForkError(
                "column names must be a list of strings", file=where, key=f"column_names.{source}"
            )
        if source in values["dims"] and len(names) != values["dims"][source]:
            raise ForkError(
                f"{len(names)} names for {values['dims'][source]} columns",
                file=where,
                key=f"column_names.{source}",
            )
        column_names[source] = tuple(names)

    for source, starts in values["quaternions"].items():
        dim = values["dims"].get(source)
        if not isinstance(starts, list) or not all(
            isinstance(c, int) and not isinstance(c, bool) and c >= 0 and (dim is None or c + 4 <= dim) for c in starts
        ):
            raise ForkError("quaternion block starts must be column indices with 4 columns to spare",
                            file=where, key=f"quaternions.{source}")
    for source, cols in values["discrete_actions"].items():
        dim = values["dims"].get(source)
        if source != values["action_key"] or not isinstance(cols, list) or not all(
            isinstance(c, int) and not isinstance(c, bool) and 0 <= c and (dim is None or c < dim) for c in cols
        ):
            raise ForkError("discrete action columns must be column indices of the action key",
                            file=where, key=f"discrete_actions.{source}")

    success = values["success"]
    rule = success.get("rule")
    if rule not in SUCCESS_RULES:
        raise ForkError(
            f"success rule must be one of {SUCCESS_RULES}, found {rule!r}", file=where, key="success.rule"
        )
    success_mask = success.get("mask")
    if rule == "mask" and not isinstance(success_mask, str):
        raise ForkError("the mask rule needs the name of the success mask", file=where, key="success.mask")

    pairing = values["pairing"]
    pairing_rule, pairing_atol = None, 0.0
    if pairing is not None:
        pairing_rule = pairing.get("rule")
        if pairing_rule not in PAIRING_RULES:
            raise ForkError(
                f"pairing rule must be one of {PAIRING_RULES}, found {pairing_rule!r}",
                file=where,
                key="pairing.rule",
            )
        pairing_atol = pairing.get("atol", 1e-9)
        if isinstance(pairing_atol, bool) or not isinstance(pairing_atol, (int, float)) or pairing_atol < 0:
            raise ForkError("atol must be a non-negative number", file=where, key="pairing.atol")

    return AdapterSpec(
        family=values["family"],
        task=values["task"],
        fps=values["fps"],
        state_keys=tuple(values["state_keys"]),
        environment_state_keys=tuple(values["environment_state_keys"]),
        action_key=values["action_key"],
        reward_key=values["reward_key"],
        done_key=values["done_key"],
        cameras=dict(values["cameras"]),
        dims=dict(values["dims"]),
        column_names=column_names,
        success_rule=rule,
        success_mask=success_mask,
        pairing_rule=pairing_rule,
        pairing_atol=float(pairing_atol),
        robot_type=values["robot_type"],
        description=values["description"],
        path=path,
        quaternions={k: tuple(v) for k, v in values["quaternions"].items()},
        discrete_actions={k: tuple(v) for k, v in values["discrete_actions"].items()},
    )


def _resolve(adapter: str | Path) -> Path:
    text = str(adapter)
    if isinstance(adapter, Path) or text.endswith(".json") or "/" in text or "\\" in text:
        path = Path(adapter)
        if not path.is_file():
            raise ForkError("adapter spec not found", file=path)
        return path
    for folder in adapter_dirs():
        candidate = folder / f"{text}.json"
        if candidate.is_file():
            return candidate
    raise ForkError(
        f"unknown adapter family {text!r}; known: {available_adapters()} (or pass a path to a JSON spec)"
    )


def _typed(value, kind, where, key):
    if isinstance(value, bool) and kind is int:
        raise ForkError(f"expected an integer, found {value!r}", file=where, key=key)
    if not isinstance(value, kind):
        raise ForkError(f"expected {_kind_name(kind)}, found {type(value).__name__}", file=where, key=key)
    return value


def _kind_name(kind) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join("null" if k is type(None) else k.__name__ for k in kinds)


def _check_names(names: list, where, key: str) -> None:
    if not all(isinstance(n, str) and n for n in names):
        raise ForkError("must be a list of non-empty strings", file=where, key=key)
    if len(set(names)) != len(names):
        raise ForkError(f"repeated keys in {names}", file=where, key=key)
