"""Column roles of a LeRobotDataset for mining, read from the data, never from constants.

- observation columns: the features in `state_keys` (default observation.state, then observation.environment_state
  where present), concatenated; among them the quaternion blocks (4 columns each, made sign-continuous before
  mining) and the rest ("positions": every other continuous state column);
- action columns: the features in `action_keys` (default `action`), concatenated; each continuous or discrete
  (a command such as a gripper open/close).

Where the roles come from, first match wins: the caller's overrides (`--quaternion-columns`,
`--discrete-action-columns`), `meta/lerobot_fork_roles.json` (written by `lerobot-fork convert` from its adapter
spec), then inference from the feature `names` in meta/info.json and the values:
- four consecutive columns named `<prefix>quat<...>` with one prefix, or named qx, qy, qz, qw (any separator or
  order of the four), form a quaternion block;
- an action column with at most 3 distinct values over the whole dataset is discrete.
Column references in overrides and in the roles file are `feature:index` (index within that feature), or a
plain index into the concatenation.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from lerobot_fork.errors import ForkError

ROLES_FORMAT = "lerobot_fork.roles/1"
ROLES_PATH = "meta/lerobot_fork_roles.json"
MAX_DISCRETE_VALUES = 3  # an action column with at most this many distinct values is a command
PENDING = "values, from the scan"  # source of discrete action columns a caller infers later (`with_discrete`)
_QUAT_AXIS = re.compile(r"^(?P<prefix>(?:.*[._\-/ ])?)q(?P<axis>[xyzw])$")  # qx, eef.qw, ...


@dataclass(frozen=True)
class ColumnRoles:
    state_keys: tuple[str, ...]  # observation features, concatenated in this order
    state_names: tuple[str, ...]  # one name per observation column ("feature:index" where unnamed)
    action_keys: tuple[str, ...]
    action_names: tuple[str, ...]
    quaternion_starts: tuple[int, ...]  # first column of each 4-column quaternion block (in the concatenation)
    discrete_action_columns: tuple[int, ...]  # action columns compared as commands
    source: dict  # role -> where it came from ("override", "roles file", "feature names", "values", "none")
    state_dims: tuple[int, ...] = ()  # columns per state feature
    action_dims: tuple[int, ...] = ()  # columns per action feature

    @property
    def position_columns(self) -> tuple[int, ...]:
        quat = {s + k for s in self.quaternion_starts for k in range(4)}
        return tuple(i for i in range(len(self.state_names)) if i not in quat)

    @property
    def continuous_action_columns(self) -> tuple[int, ...]:
        return tuple(i for i in range(len(self.action_names)) if i not in set(self.discrete_action_columns))

    def refs(self, columns, side: str) -> list[str]:
        """'feature:index' references of concatenated columns of the observation (side "state") or action."""
        keys, dims = (self.state_keys, self.state_dims) if side == "state" else (self.action_keys, self.action_dims)
        owner = [(key, i) for key, dim in zip(keys, dims) for i in range(dim)]
        return [f"{owner[c][0]}:{owner[c][1]}" for c in columns]

    def with_discrete(self, columns) -> ColumnRoles:
        """These roles with the discrete action columns inferred from the values (those left PENDING)."""
        if self.source.get("discrete_actions") != PENDING:
            return self
        return replace(self, discrete_action_columns=tuple(sorted(int(c) for c in columns)),
                       source={**self.source, "discrete_actions": f"values (<= {MAX_DISCRETE_VALUES} distinct)"})

    def as_report(self) -> dict:
        d = asdict(self)
        d["position_columns"] = list(self.position_columns)
        d["continuous_action_columns"] = list(self.continuous_action_columns)
        d["quaternion_blocks"] = [list(self.state_names[s:s + 4]) for s in self.quaternion_starts]
        d["discrete_action_names"] = [self.action_names[i] for i in self.discrete_action_columns]
        return json.loads(json.dumps(d))

    def describe(self) -> str:
        quats = ", ".join("[" + " ".join(self.state_names[s:s + 4]) + "]" for s in self.quaternion_starts) or "none"
        disc = ", ".join(self.action_names[i] for i in self.discrete_action_columns) or "none"
        return (f"roles: observation {'+'.join(self.state_keys)} ({len(self.state_names)} columns), quaternion "
                f"blocks {quats} ({self.source['quaternions']}); action {'+'.join(self.action_keys)} "
                f"({len(self.action_names)} columns), discrete {disc} ({self.source['discrete_actions']})")


def column_roles(dataset, *, state_keys=None, action_keys=None, quaternion_columns=None,
                 discrete_action_columns=None, action_values: np.ndarray | None = None,
                 quaternion_source: str = "override", defer_discrete: bool = False) -> ColumnRoles:
    """Roles of `dataset` (module doc). action_values: the concatenated action columns of every frame [N, A], for
    the discrete inference (read from the dataset when None). defer_discrete: where the discrete action columns
    would be inferred from the values, leave them PENDING for the caller's `with_discrete` (curate infers them
    in its scan, which reads every episode anyway)."""
    from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

    features = dataset.meta.features
    info = Path(dataset.root) / "meta" / "info.json"
    if state_keys is None:
        state_keys = [k for k in (OBS_STATE, OBS_ENV_STATE) if k in features]
        if not state_keys:
            raise ForkError(f"the dataset has neither {OBS_STATE} nor {OBS_ENV_STATE}; name the observation "
                            "features with --state-keys", file=info)
    action_keys = [ACTION] if action_keys is None else list(action_keys)
    for key in [*state_keys, *action_keys]:
        ft = features.get(key)
        if ft is None:
            raise ForkError(f"no such feature (features: {', '.join(features)})", file=info, key=key)
        if ft["dtype"] in ("image", "video", "string") or len(ft["shape"]) != 1:
            raise ForkError(f"not a low-dim feature ({ft['dtype']} {tuple(ft['shape'])})", file=info, key=key)
    state_names = _names(features, state_keys)
    action_names = _names(features, action_keys)
    stored = read_roles_file(dataset.root)
    source = {}
    if quaternion_columns is not None:
        starts, source["quaternions"] = _columns(quaternion_columns, state_keys, features, info), quaternion_source
    elif stored is not None and "quaternion_columns" in stored:
        starts, source["quaternions"] = _columns(stored["quaternion_columns"], state_keys, features,
                                                 Path(dataset.root) / ROLES_PATH, missing_ok=True), "roles file"
    else:
        starts = infer_quaternion_blocks(state_names, state_keys, features)
        source["quaternions"] = "feature names" if starts else "none found in the feature names"
    _check_blocks(starts, len(state_names), info)
    if discrete_action_columns is not None:
        discrete, source["discrete_actions"] = _columns(discrete_action_columns, action_keys, features, info), "override"
    elif stored is not None and "discrete_action_columns" in stored:
        discrete = _columns(stored["discrete_action_columns"], action_keys, features, Path(dataset.root) / ROLES_PATH,
                            missing_ok=True)
        source["discrete_actions"] = "roles file"
    elif defer_discrete:
        discrete, source["discrete_actions"] = [], PENDING
    else:
        if action_values is not None:
            discrete = infer_discrete_columns(action_values)
        elif getattr(dataset, "episode_reader", None) is not None:  # a SourceDataset: one episode at a time
            reader = dataset.episode_reader
            discrete = discrete_columns_of((reader.columns(e, action_keys) for e in range(reader.total_episodes)),
                                           len(action_names))
        else:
            discrete = infer_discrete_columns(_all_values(dataset, action_keys))
        source["discrete_actions"] = f"values (<= {MAX_DISCRETE_VALUES} distinct)"
    for d in discrete:
        if not 0 <= d < len(action_names):
            raise ForkError(f"discrete action column {d} outside 0..{len(action_names) - 1}", file=info)
    return ColumnRoles(tuple(state_keys), tuple(state_names), tuple(action_keys), tuple(action_names),
                       tuple(sorted(starts)), tuple(sorted(discrete)), source,
                       tuple(int(features[k]["shape"][0]) for k in state_keys),
                       tuple(int(features[k]["shape"][0]) for k in action_keys))


def infer_quaternion_blocks(names, keys, features) -> list[int]:
    """Starts of 4-column quaternion blocks from column names, within each feature.

    >>> infer_quaternion_blocks(["x", "y", "eef_quat_0", "eef_quat_1", "eef_quat_2", "eef_quat_3"], ["s"],
    ...                         {"s": {"shape": [6]}})
    [2]
    >>> infer_quaternion_blocks(["qw", "qx", "qy", "qz", "z"], ["s"], {"s": {"shape": [5]}})
    [0]
    """
    starts, offset = [], 0
    for key in keys:
        dim = int(features[key]["shape"][0])
        local = [str(n).split(":", 1)[-1] if str(n).startswith(f"{key}:") else str(n) for n in names[offset:offset + dim]]
        i = 0
        while i + 4 <= dim:
            if _is_quaternion(local[i:i + 4]):
                starts.append(offset + i)
                i += 4
            else:
                i += 1
        offset += dim
    return starts


def _is_quaternion(four: list[str]) -> bool:
    lowered = [n.lower() for n in four]
    if all("quat" in n for n in lowered):
        return len({n.split("quat")[0] for n in lowered}) == 1 and len(set(lowered)) == 4
    parts = [_QUAT_AXIS.match(n) for n in lowered]
    return all(parts) and len({p["prefix"] for p in parts}) == 1 and sorted(p["axis"] for p in parts) == list("wxyz")


def infer_discrete_columns(values: np.ndarray, max_values: int = MAX_DISCRETE_VALUES) -> list[int]:
    """Columns of values [N, A] with at most `max_values` distinct values.

    >>> infer_discrete_columns(np.array([[0.1, -1.0], [0.3, 1.0], [0.2, 1.0], [0.5, -1.0]]))
    [1]
    """
    values = np.asarray(values)
    return [j for j in range(values.shape[1]) if len(np.unique(values[:, j])) <= max_values]


def discrete_columns_of(chunks, width: int, max_values: int = MAX_DISCRETE_VALUES) -> list[int]:
    """`infer_discrete_columns` over the concatenation of `chunks` ([T_k, width] each), holding only each
    column's distinct values (dropped once there are more than `max_values`)."""
    seen: dict[int, np.ndarray] = {j: np.empty(0) for j in range(width)}
    for values in chunks:
        seen = merge_distinct(seen, {j: values[:, j] for j in seen}, max_values)
    return sorted(seen)


def merge_distinct(seen: dict, more: dict, max_values: int = MAX_DISCRETE_VALUES) -> dict:
    """{column: distinct values} of `seen` joined with `more`'s values of the same columns; a column missing from
    either, or with more than `max_values` values, is dropped (it is not discrete)."""
    joined = {j: np.union1d(v, more[j]) for j, v in seen.items() if j in more}
    return {j: v for j, v in joined.items() if len(v) <= max_values}


def read_roles_file(root) -> dict | None:
    path = Path(root) / ROLES_PATH
    if not path.is_file():
        return None
    try:
        roles = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ForkError(f"cannot read the roles file: {err}", file=path) from None
    if not isinstance(roles, dict) or roles.get("format") != ROLES_FORMAT:
        raise ForkError(f"format must be {ROLES_FORMAT!r}", file=path, key="format")
    for key in ("quaternion_columns", "discrete_action_columns"):
        if key in roles and not (isinstance(roles[key], list) and all(isinstance(c, (str, int)) for c in roles[key])):
            raise ForkError("must be a list of 'feature:index' strings or indices", file=path, key=key)
    return roles


def write_roles_file(root, *, quaternion_columns=(), discrete_action_columns=()) -> Path:
    """Write meta/lerobot_fork_roles.json (atomically); columns as 'feature:index' strings."""
    path = Path(root) / ROLES_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(json.dumps({"format": ROLES_FORMAT, "quaternion_columns": list(quaternion_columns),
                               "discrete_action_columns": list(discrete_action_columns)}, indent=1))
    os.replace(tmp, path)
    return path


def quaternion_starts(refs, dataset, keys, where) -> list[int]:
    """'feature:index' (or plain index) starts of quaternion blocks -> checked starts in the concatenation of the
    features `keys`; blocks of features outside `keys` are left out. `where` names the file the refs came from.

    >>> class _Meta: features = {"observation.state": {"shape": [7]}, "observation.environment_state": {"shape": [4]}}
    >>> class _Dataset: meta = _Meta()
    >>> quaternion_starts(["observation.state:3", "observation.environment_state:0", "action:0"], _Dataset(),
    ...                   ["observation.state", "observation.environment_state"], "roles.json")
    [3, 7]
    """
    features = dataset.meta.features
    starts = _columns(refs, keys, features, where, missing_ok=True)
    _check_blocks(starts, sum(int(features[k]["shape"][0]) for k in keys), where)
    return starts


def _names(features, keys) -> list[str]:
    names = []
    for key in keys:
        dim = int(features[key]["shape"][0])
        given = features[key].get("names")
        if isinstance(given, dict):  # lerobot's {"axes": [...]} form
            given = next(iter(given.values()), None)
        given = list(given) if isinstance(given, (list, tuple)) and len(given) == dim else None
        names += [str(n) for n in given] if given else [f"{key}:{i}" for i in range(dim)]
    return names


def _columns(refs, keys, features, where, missing_ok=False) -> list[int]:
    """'feature:index' or plain integer references -> indices into the concatenation of `keys`."""
    offsets, offset = {}, 0
    for key in keys:
        offsets[key] = offset
        offset += int(features[key]["shape"][0])
    out = []
    for ref in refs:
        if isinstance(ref, (int, np.integer)) or (isinstance(ref, str) and ref.strip().isdigit()):
            col = int(ref)
        else:
            key, _, idx = str(ref).rpartition(":")
            if key not in offsets:
                if missing_ok:  # a role of a feature this mining does not read
                    continue
                raise ForkError(f"column {ref!r}: feature {key!r} is not among {list(keys)}", file=where)
            if not idx.isdigit() or int(idx) >= int(features[key]["shape"][0]):
                raise ForkError(f"column {ref!r}: index outside {key} (dim {features[key]['shape'][0]})", file=where)
            col = offsets[key] + int(idx)
        if not 0 <= col < offset:
            raise ForkError(f"column {ref!r} outside 0..{offset - 1}", file=where)
        out.append(col)
    return sorted(set(out))


def _check_blocks(starts, dim, where):
    covered = []
    for s in sorted(starts):
        if s + 4 > dim:
            raise ForkError(f"quaternion block at column {s} runs past the {dim} observation columns", file=where)
        if covered and s < covered[-1] + 4:
            raise ForkError(f"quaternion blocks at columns {covered[-1]} and {s} overlap", file=where)
        covered.append(s)


def _all_values(dataset, keys) -> np.ndarray:
    cols = dataset.hf_dataset.select_columns(list(keys)).with_format("numpy")[:]
    n = len(cols[keys[0]])
    return np.concatenate([np.asarray(cols[k], np.float64).reshape(n, -1) for k in keys], axis=1)  # [N, A]
