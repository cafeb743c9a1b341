"""Read a RoboMimic HDF5 file through an adapter spec: validated episodes as numpy arrays plus metadata.

RoboMimic layout (robomimic docs, "Dataset Structure"):
    data.attrs["env_args"]                  JSON: env_name, type, env_kwargs
    data/demo_N/actions [T, A], rewards [T], dones [T], states [T, S], obs/<key> [T, ...]
    data/demo_N.attrs["num_samples"], ["model_file"] (MJCF xml)
    mask/<filter_key>                       array of demo names (bytes)
Ground truth written by lerobot-fork's generator, when present: demo attrs lerobot_fork_pair_id,
lerobot_fork_role, lerobot_fork_true_fork, lerobot_fork_command_fork, lerobot_fork_failure_mode.

Each demo is read with one h5py read per key and checked with vectorised numpy (no per-frame Python).
Whatever h5py raises on a damaged file (a corrupt object header is a KeyError, a bad attribute a ValueError or
TypeError) becomes a ForkError naming the file, the demo and the key being read. Float features stored as
bool/uint8/float16/integers and finite values beyond `plausible_abs` load, with one warning line each in
`reader.warnings` (datasets.plausibility); ground-truth attributes outside the episode are errors.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from lerobot.utils.constants import ACTION, DONE, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE, REWARD

from lerobot_fork.datasets.adapter_spec import AdapterSpec
from lerobot_fork.datasets.plausibility import PLAUSIBLE_ABS, Warnings
from lerobot_fork.errors import ForkError

GROUND_TRUTH_ATTRS = {  # sidecar field -> demo attribute written by the generator
    "pair_id": "lerobot_fork_pair_id",
    "role": "lerobot_fork_role",
    "true_fork": "lerobot_fork_true_fork",
    "command_fork": "lerobot_fork_command_fork",
    "failure_mode": "lerobot_fork_failure_mode",
}
ROLES = ("success", "failure")
FORK_ATTRS = ("true_fork", "command_fork")  # -1 (a success: no fork) or a frame of the episode
# what h5py and numpy raise on damaged files and attributes (a corrupt object header is a KeyError)
_READ_ERRORS = (KeyError, OSError, RuntimeError, ValueError, TypeError, UnicodeDecodeError, AttributeError,
                IndexError)
DEFAULT_MIN_LENGTH = 20  # H + Delta of the fork rule: shorter demos cannot be mined


@dataclass(frozen=True)
class SourceEpisode:
    """One demo: the frames per LeRobot feature and what the sidecar keeps about it."""

    demo: str  # e.g. "demo_7"
    frames: dict[str, np.ndarray]  # {feature key: [T, ...]}
    record: dict  # source_demo, success, return, masks, init_state, model_file, pair_id, role, true_fork, failure_mode

    @property
    def length(self) -> int:
        return len(self.frames[ACTION])


class RobomimicReader:
    """An open RoboMimic HDF5 file. Use as a context manager; iterate for `SourceEpisode`s in demo order.

    `state_keys` replaces the spec's state keys. `cameras=None` takes the spec's cameras that the file has,
    `cameras=[]` none, and a list names obs keys that must be present. Demos shorter than `min_length`
    frames are refused. `warnings.lines()` lists the dtype casts and implausible values met so far.

    >>> with RobomimicReader(path, load_adapter_spec("robomimic_can_paired")) as reader:  # doctest: +SKIP
    ...     reader.features[OBS_STATE]["shape"], len(reader)
    ((9,), 200)
    """

    def __init__(
        self,
        hdf5: Path,
        spec: AdapterSpec,
        *,
        state_keys: list[str] | None = None,
        cameras: list[str] | None = None,
        min_length: int = DEFAULT_MIN_LENGTH,
        plausible_abs: float = PLAUSIBLE_ABS,
    ):
        self.path = Path(hdf5)
        self.warnings = Warnings(plausible_abs)
        self._at: tuple[str | None, str | None] = (None, None)  # (demo, key) being read, for error messages
        self.spec = spec
        self.state_keys = tuple(state_keys) if state_keys is not None else spec.state_keys
        self.env_keys = spec.environment_state_keys
        self.min_length = int(min_length)
        self._requested_cameras = tuple(cameras) if cameras is not None else None
        if not self.state_keys:
            raise ForkError("at least one state key is needed", file=self.path, key="state_keys")
        if self.min_length < 1:
            raise ForkError(f"min_length must be at least 1, found {min_length}", file=self.path)
        if not self.path.is_file():
            raise ForkError("HDF5 file not found", file=self.path)
        try:
            self._file = h5py.File(self.path, "r")
        except (OSError, ValueError) as err:
            raise ForkError(f"cannot open HDF5 (corrupt or truncated?): {err}", file=self.path) from err
        try:
            with self._reading(None, "data"):
                self._open()
        except BaseException:
            self._file.close()
            raise

    def _reading(self, demo: str | None, key: str | None):
        """Context: h5py/numpy errors inside become a ForkError naming the file, demo and key being read."""
        self._at = (demo, key)
        return _ReadGuard(self)

    # -- layout -------------------------------------------------------------------------------------------

    def _open(self) -> None:
        data = self._file.get("data")
        if not isinstance(data, h5py.Group):
            raise ForkError("no 'data' group", file=self.path, key="data")
        self._data = data
        self.demos = sorted((str(name) for name in data), key=_natural_key)
        if not self.demos:
            raise ForkError("no demos under data/", file=self.path, key="data")
        self.env_args = self._env_args()
        self.masks = self._masks()
        if self.spec.success_rule == "mask" and self.spec.success_mask not in self.masks:
            raise ForkError(
                f"the success rule needs mask {self.spec.success_mask!r}; masks: {sorted(self.masks)}",
                file=self.path,
                key=f"mask/{self.spec.success_mask}",
            )
        first = self.demos[0]
        self.columns = {key: self._columns(first, f"obs/{key}") for key in (*self.state_keys, *self.env_keys)}
        self.columns[self.spec.action_key] = self._columns(first, self.spec.action_key)
        self.cameras = self._cameras(first)
        self.features = self._features(first)

    def _env_args(self) -> dict:
        self._at = (None, "data.attrs/env_args")
        raw = self._data.attrs.get("env_args")
        if raw is None:
            raise ForkError(
                "missing attribute (needed to rebuild the simulator)",
                file=self.path,
                key="data.attrs/env_args",
            )
        try:
            env_args = json.loads(_text(raw))
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise ForkError(f"not valid JSON: {err}", file=self.path, key="data.attrs/env_args") from err
        if not isinstance(env_args, dict):
            raise ForkError("must be a JSON object", file=self.path, key="data.attrs/env_args")
        return env_args

    def _masks(self) -> dict[str, frozenset[str]]:
        group = self._file.get("mask")
        if group is None:
            return {}
        masks = {}
        for name in group:
            self._at = (None, f"mask/{name}")
            try:
                masks[name] = frozenset(_text(v) for v in np.atleast_1d(group[name][()]))
            except _READ_ERRORS as err:
                raise ForkError(f"cannot read (corrupt file?): {type(err).__name__}: {err}", file=self.path,
                                key=f"mask/{name}") from err
        return masks

    def _columns(self, demo: str, key: str) -> int:
        """Number of columns of a [T, D] source key, from the spec or else from the first demo."""
        self._at = (demo, key)
        dataset = self._child(self._child(self._data, demo, demo, f"data/{demo}"), key, demo, key)
        if not isinstance(dataset, h5py.Dataset):
            raise ForkError("missing key", file=self.path, episode=demo, key=key)
        if dataset.ndim != 2:
            raise ForkError(
                f"expected [T, D], found shape {dataset.shape}", file=self.path, episode=demo, key=key
            )
        source = key.removeprefix("obs/")
        expected = self.spec.dims.get(source)
        if expected is not None and dataset.shape[1] != expected:
            raise ForkError(
                f"expected {expected} columns, found {dataset.shape[1]}",
                file=self.path,
                episode=demo,
                key=key,
            )
        return int(dataset.shape[1])

    def _cameras(self, demo: str) -> dict[str, str]:
        """obs key -> camera name: the spec's cameras present in the file, or the requested ones (all required)."""
        self._at = (demo, "obs")
        obs = self._child(self._child(self._data, demo, demo, f"data/{demo}"), "obs", demo, "obs")
        obs = obs if isinstance(obs, h5py.Group) else {}
        if self._requested_cameras is None:
            keys = [key for key in self.spec.cameras if key in obs]
        else:
            keys = list(self._requested_cameras)
            for key in keys:
                if key not in obs:
                    raise ForkError("camera not in the file", file=self.path, episode=demo, key=f"obs/{key}")
        cameras = {}
        for key in keys:
            self._at = (demo, f"obs/{key}")
            shape, dtype = obs[key].shape, obs[key].dtype
            if len(shape) != 4 or shape[3] != 3 or dtype != np.uint8:
                raise ForkError(
                    f"expected uint8 images [T, H, W, 3], found {dtype} {shape}",
                    file=self.path,
                    episode=demo,
                    key=f"obs/{key}",
                )
            cameras[key] = self.spec.cameras.get(key, key.removesuffix("_image"))
        return cameras

    def _features(self, demo: str) -> dict[str, dict]:
        features = {OBS_STATE: self._vector_feature(self.state_keys, "obs/")}
        if self.env_keys:
            features[OBS_ENV_STATE] = self._vector_feature(self.env_keys, "obs/")
        for key, name in self.cameras.items():
            shape = tuple(int(n) for n in self._data[demo]["obs"][key].shape[1:])
            features[f"{OBS_IMAGES}.{name}"] = {
                "dtype": "image",
                "shape": shape,
                "names": ["height", "width", "channels"],
            }
        features[ACTION] = self._vector_feature((self.spec.action_key,), "")
        features[REWARD] = {"dtype": "float32", "shape": (1,), "names": [self.spec.reward_key]}
        features[DONE] = {"dtype": "bool", "shape": (1,), "names": [self.spec.done_key]}
        return features

    def _vector_feature(self, keys: tuple[str, ...], prefix: str) -> dict:
        """float32 feature of the concatenated keys; `names` say which source key fills which column."""
        names = []
        for key in keys:
            given = self.spec.column_names.get(key)
            width = self.columns[key]
            if given is not None and len(given) != width:
                raise ForkError(
                    f"{len(given)} column names for {width} columns", file=self.path, key=f"{prefix}{key}"
                )
            names += (
                [f"{key}.{n}" for n in given] if given is not None else [f"{key}_{i}" for i in range(width)]
            )
        return {"dtype": "float32", "shape": (len(names),), "names": names}

    # -- episodes -----------------------------------------------------------------------------------------

    def __len__(self) -> int:
        return len(self.demos)

    def __iter__(self) -> Iterator[SourceEpisode]:
        for demo in self.demos:
            yield self.read_episode(demo)

    def read_episode(self, demo: str) -> SourceEpisode:
        """Read and validate one demo; any problem is a ForkError naming the file, the demo and the key."""
        with self._reading(demo, f"data/{demo}"):
            return self._read_episode(demo)

    def _read_episode(self, demo: str) -> SourceEpisode:
        group = self._child(self._data, demo, demo, f"data/{demo}")
        if not isinstance(group, h5py.Group):
            raise ForkError("missing demo", file=self.path, episode=demo, key=f"data/{demo}")
        spec = self.spec
        actions = self._vector(group, demo, spec.action_key)  # [T, A]
        length = len(actions)
        if length == 0:
            raise ForkError("empty demo (0 frames)", file=self.path, episode=demo, key=spec.action_key)
        if length < self.min_length:
            raise ForkError(
                f"{length} frames, fewer than the minimum {self.min_length} (H + Delta of the fork rule)",
                file=self.path,
                episode=demo,
                key=spec.action_key,
            )
        attrs = self._attrs(group, demo)  # one read of the demo's attributes
        num_samples = attrs.get("num_samples")
        if num_samples is not None:
            num_samples = self._integer(num_samples, demo, "attrs/num_samples")
            if num_samples != length:
                raise ForkError(
                    f"says {num_samples} frames, actions have {length}",
                    file=self.path,
                    episode=demo,
                    key="attrs/num_samples",
                )

        frames = {OBS_STATE: self._concat(group, demo, self.state_keys, length)}
        if self.env_keys:
            frames[OBS_ENV_STATE] = self._concat(group, demo, self.env_keys, length)
        for key, name in self.cameras.items():
            frames[f"{OBS_IMAGES}.{name}"] = self._images(group, demo, key, length)
        frames[ACTION] = actions
        rewards = self._scalar(group, demo, spec.reward_key, length)  # [T]
        frames[REWARD] = rewards
        frames[DONE] = self._scalar(group, demo, spec.done_key, length, float_feature=False) != 0  # [T] bool
        return SourceEpisode(demo=demo, frames=frames, record=self._record(group, attrs, demo, rewards))

    def _child(self, group, key: str, demo: str | None, where: str):
        """group[key], None when no such link; a link that does not open (corrupt header) is a ForkError."""
        if group is None or not isinstance(group, h5py.Group):
            return None
        self._at = (demo, where)
        try:
            if key not in group:
                return None
            return group[key]
        except _READ_ERRORS as err:
            raise ForkError(f"cannot open (corrupt object header?): {type(err).__name__}: {err}",
                            file=self.path, episode=demo, key=where) from err

    def _attrs(self, group: h5py.Group, demo: str) -> dict:
        attrs = {}
        for name in group.attrs:
            self._at = (demo, f"attrs/{name}")
            try:
                attrs[name] = group.attrs[name]
            except _READ_ERRORS as err:
                raise ForkError(f"cannot read attribute (corrupt file?): {type(err).__name__}: {err}",
                                file=self.path, episode=demo, key=f"attrs/{name}") from err
        return attrs

    def _integer(self, raw, demo: str, key: str) -> int:
        value = np.asarray(raw)
        if value.ndim != 0 or value.dtype.kind not in "iu":
            raise ForkError(f"expected an integer, found {raw!r} ({value.dtype})", file=self.path, episode=demo,
                            key=key)
        return int(value)

    def _record(self, group: h5py.Group, attrs: dict, demo: str, rewards: np.ndarray) -> dict:
        total = float(np.sum(rewards, dtype=np.float64))
        if self.spec.success_rule == "return_positive":
            success = total > 0
        elif self.spec.success_rule == "mask":
            success = demo in self.masks[self.spec.success_mask]
        else:  # all_success
            success = True
        init_state = self._read(group, demo, "states", rows=0).astype(np.float64)  # [S]
        if init_state.ndim != 1 or not np.all(np.isfinite(init_state)):
            raise ForkError(
                "initial state must be a finite vector", file=self.path, episode=demo, key="states"
            )
        model_file = attrs.get("model_file")
        if model_file is None:
            raise ForkError(
                "missing attribute (needed to rebuild the simulator)",
                file=self.path,
                episode=demo,
                key="attrs/model_file",
            )
        length = len(rewards)
        record = {
            "source_demo": demo,
            "success": bool(success),
            "return": total,
            "masks": sorted(name for name, members in self.masks.items() if demo in members),
            "init_state": init_state.tolist(),
            "model_file": _text(model_file),
            **self._ground_truth(attrs, demo, length),
        }
        if record["role"] is None:
            record["role"] = "success" if success else "failure"
        elif record["role"] != ("success" if success else "failure"):
            raise ForkError(
                f"role {record['role']!r} contradicts the success label ({self.spec.success_rule}: {bool(success)})",
                file=self.path,
                episode=demo,
                key=f"attrs/{GROUND_TRUTH_ATTRS['role']}",
            )
        return record

    def _ground_truth(self, attrs: dict, demo: str, length: int) -> dict:
        values = {}
        for field, attr in GROUND_TRUTH_ATTRS.items():
            raw = attrs.get(attr)
            key = f"attrs/{attr}"
            if raw is None:
                values[field] = None
            elif field in ("pair_id", "true_fork", "command_fork"):
                value = np.asarray(raw)
                if value.ndim != 0 or value.dtype.kind not in "iu":
                    raise ForkError(
                        f"expected an integer, found {raw!r}", file=self.path, episode=demo, key=key
                    )
                values[field] = int(value)
                if field == "pair_id" and values[field] < 0:
                    raise ForkError(f"pair id must be >= 0, found {values[field]}", file=self.path, episode=demo,
                                    key=key)
                if field in FORK_ATTRS and not (values[field] == -1 or 0 <= values[field] < length):
                    raise ForkError(f"{values[field]} is outside the episode (frames 0..{length - 1}; -1 for "
                                    "no fork)", file=self.path, episode=demo, key=key)
            else:
                values[field] = _text(raw)
                if field == "role" and values[field] not in ROLES:
                    raise ForkError(
                        f"expected one of {ROLES}, found {values[field]!r}",
                        file=self.path,
                        episode=demo,
                        key=key,
                    )
        return values

    # -- arrays -------------------------------------------------------------------------------------------

    def _read(self, group: h5py.Group, demo: str, key: str, rows=()) -> np.ndarray:
        dataset = self._child(group, key, demo, key)
        if not isinstance(dataset, h5py.Dataset):
            raise ForkError("missing key", file=self.path, episode=demo, key=key)
        self._at = (demo, key)
        try:
            return np.asarray(dataset[rows])
        except _READ_ERRORS as err:
            raise ForkError(
                f"cannot read (corrupt or truncated file?): {err}", file=self.path, episode=demo, key=key
            ) from err

    def _vector(self, group: h5py.Group, demo: str, key: str) -> np.ndarray:
        """A float32 [T, D] source key, checked for shape, columns and finite values."""
        values = self._read(group, demo, key)
        self.warnings.check(self.path, demo, key, values)
        if values.ndim != 2 or values.shape[1] != self.columns[key.removeprefix("obs/")]:
            raise ForkError(
                f"expected [T, {self.columns[key.removeprefix('obs/')]}], found shape {values.shape}",
                file=self.path,
                episode=demo,
                key=key,
            )
        return _finite_float32(values, self.path, demo, key)

    def _concat(self, group: h5py.Group, demo: str, keys: tuple[str, ...], length: int) -> np.ndarray:
        parts = []
        for key in keys:
            part = self._vector(group, demo, f"obs/{key}")  # [T, d]
            if len(part) != length:
                raise ForkError(
                    f"{len(part)} frames, actions have {length}",
                    file=self.path,
                    episode=demo,
                    key=f"obs/{key}",
                )
            parts.append(part)
        return np.concatenate(parts, axis=1)  # [T, sum d]

    def _scalar(self, group: h5py.Group, demo: str, key: str, length: int, float_feature: bool = True) -> np.ndarray:
        values = self._read(group, demo, key)
        if values.ndim == 2 and values.shape[1] == 1:
            values = values[:, 0]
        if values.shape != (length,):
            raise ForkError(
                f"expected shape ({length},), found {values.shape}", file=self.path, episode=demo, key=key
            )
        if values.dtype.kind not in "biuf":
            raise ForkError(f"expected numbers, found {values.dtype}", file=self.path, episode=demo, key=key)
        if float_feature:
            self.warnings.check(self.path, demo, key, values)
        return _finite_float32(values, self.path, demo, key)  # [T]

    def _images(self, group: h5py.Group, demo: str, key: str, length: int) -> np.ndarray:
        images = self._read(group, demo, f"obs/{key}")  # [T, H, W, 3] uint8
        expected = (length, *self.features[f"{OBS_IMAGES}.{self.cameras[key]}"]["shape"])
        if images.shape != expected or images.dtype != np.uint8:
            raise ForkError(
                f"expected uint8 {expected}, found {images.dtype} {images.shape}",
                file=self.path,
                episode=demo,
                key=f"obs/{key}",
            )
        return images

    # -- context ------------------------------------------------------------------------------------------

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> RobomimicReader:  # noqa: PYI034
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _ReadGuard:
    def __init__(self, reader: RobomimicReader):
        self._reader = reader

    def __enter__(self):
        return self

    def __exit__(self, kind, err, tb):
        if kind is None or not issubclass(kind, _READ_ERRORS) or isinstance(err, ForkError):
            return False
        demo, key = self._reader._at
        raise ForkError(f"cannot read (corrupt file?): {kind.__name__}: {err}", file=self._reader.path,
                        episode=demo, key=key) from err


def pair_ids_by_init_state(
    init_states: list[list[float]], success: list[bool], atol: float
) -> list[int | None]:
    """Pair each success with the one failure that starts from the same initial state (max |diff| <= atol).

    Only one-to-one matches are paired; pair ids count up in the order of the successes. Others get None.
    """
    ids: list[int | None] = [None] * len(init_states)
    sizes = {len(s) for s in init_states}
    if len(sizes) != 1:
        return ids
    states = np.asarray(init_states, dtype=np.float64)  # [N, S]
    ok = np.asarray(success, dtype=bool)  # [N]
    wins, losses = np.flatnonzero(ok), np.flatnonzero(~ok)
    if len(wins) == 0 or len(losses) == 0:
        return ids
    close = np.max(np.abs(states[wins, None, :] - states[None, losses, :]), axis=2) <= atol  # [W, L]
    unique = (close.sum(axis=1) == 1)[:, None] & (close.sum(axis=0) == 1)[None, :] & close  # [W, L]
    for pair_id, (w, f) in enumerate(zip(*np.nonzero(unique), strict=True)):
        ids[wins[w]] = ids[losses[f]] = pair_id
    return ids


def _finite_float32(values: np.ndarray, path: Path, demo: str, key: str) -> np.ndarray:
    if values.dtype.kind not in "biuf":
        raise ForkError(f"expected numbers, found {values.dtype}", file=path, episode=demo, key=key)
    with np.errstate(over="ignore", invalid="ignore"):  # float64 beyond float32's range becomes inf, reported below
        values = values.astype(np.float32, copy=False)
    bad = ~np.isfinite(values)
    if bad.any():
        frame = int(np.argwhere(bad)[0][0])
        raise ForkError(
            f"{int(bad.sum())} NaN/inf values (after casting to float32), first at frame {frame}",
            file=path,
            episode=demo,
            key=key,
        )
    return values


def _text(value) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return _text(value.item())
    return str(value)


def _natural_key(name: str):
    match = re.fullmatch(r"(.*?)(\d+)", name)
    return (match.group(1), int(match.group(2)), "") if match else (name, -1, name)
