"""RoboMimic HDF5 -> LeRobotDataset v3.0 with the lerobot-fork sidecar: reader + fast writer + sidecar."""

from __future__ import annotations

import sys
from pathlib import Path

from lerobot_fork.datasets.adapter_spec import AdapterSpec, load_adapter_spec
from lerobot_fork.datasets.lerobot_writer import write_lerobot_dataset
from lerobot_fork.datasets.robomimic_reader import DEFAULT_MIN_LENGTH, RobomimicReader, pair_ids_by_init_state
from lerobot_fork.datasets.sidecar import SIDECAR_FORMAT, file_sha256, write_sidecar
from lerobot_fork.errors import ForkError


def convert_robomimic(
    hdf5: Path,
    repo_id: str,
    root: Path,
    *,
    adapter: str | Path = "robomimic_can_paired",
    state_keys: list[str] | None = None,
    cameras: list[str] | None = None,
    min_length: int = DEFAULT_MIN_LENGTH,
    overwrite: bool = False,
    progress: bool = True,
) -> Path:
    """Convert a RoboMimic HDF5 file into a LeRobotDataset at `root` and return `root`.

    Every demo becomes one episode, in demo order (demo_0, demo_1, ...); `meta/lerobot_fork.json` keeps
    per episode the success label, source demo, masks, initial state, model file and ground truth.
    A bad input raises ForkError naming the file, demo and key, and leaves nothing at `root`.
    The input file is only read. Dtype casts of float features and implausible values are warnings: one line
    each on stderr (unless not `progress`) and in the sidecar's "warnings" list, which curate's report repeats.
    """
    hdf5, root = Path(hdf5), Path(root)
    if hdf5.resolve().is_relative_to(root.resolve()):
        raise ForkError("the input lies inside the output folder", file=hdf5)
    spec = load_adapter_spec(adapter)
    with RobomimicReader(hdf5, spec, state_keys=state_keys, cameras=cameras, min_length=min_length) as reader:
        records: list[dict] = []
        episodes = _Episodes(reader, spec, records)
        write_lerobot_dataset(
            root,
            repo_id,
            spec.fps,
            reader.features,
            episodes,
            robot_type=spec.robot_type,
            overwrite=overwrite,
            before_publish=lambda staging: _publish(staging, _sidecar(hdf5, reader, spec, records), reader, spec),
            progress=progress,
        )
        if progress:
            for line in reader.warnings.lines():
                print(f"warning: {line}", file=sys.stderr)
    return root


def _publish(staging: Path, sidecar: dict, reader: RobomimicReader, spec: AdapterSpec) -> None:
    from lerobot_fork.curation.roles import write_roles_file

    write_sidecar(staging, sidecar)
    write_roles_file(staging, **spec_roles(reader.features, spec))


def spec_roles(features: dict, spec: AdapterSpec) -> dict:
    """The adapter's quaternion blocks and discrete action columns as 'feature:index' column references, found
    through the feature names the reader wrote (`<key>_<i>`, or `<key>.<name>` where the spec names columns)."""
    def column(key: str, index: int) -> str | None:
        names = [f"{key}_{index}"]
        if key in (spec.column_names or {}):
            names.append(f"{key}.{spec.column_names[key][index]}")
        for feature, ft in features.items():
            given = list(ft.get("names") or [])
            for name in names:
                if name in given:
                    return f"{feature}:{given.index(name)}"
        return None  # a key this conversion did not write (e.g. --state-keys left it out)

    quats = [column(key, b) for key, blocks in (spec.quaternions or {}).items() for b in blocks]
    discrete = [column(key, c) for key, cols in (spec.discrete_actions or {}).items() for c in cols]
    return {"quaternion_columns": [c for c in quats if c], "discrete_action_columns": [c for c in discrete if c]}


class _Episodes:
    """The reader's episodes as writer input, keeping each record for the sidecar. Sized for progress."""

    def __init__(self, reader: RobomimicReader, spec: AdapterSpec, records: list[dict]):
        self._reader, self._task, self._records = reader, spec.task, records

    def __len__(self) -> int:
        return len(self._reader)

    def __iter__(self):
        for episode in self._reader:
            self._records.append({"episode_index": len(self._records), **episode.record})
            yield {**episode.frames, "task": self._task}


def _sidecar(hdf5: Path, reader: RobomimicReader, spec: AdapterSpec, records: list[dict]) -> dict:
    if spec.pairing_rule == "same_init_state" and all(r["pair_id"] is None for r in records):
        pair_ids = pair_ids_by_init_state(
            [r["init_state"] for r in records], [r["success"] for r in records], spec.pairing_atol
        )
        records = [{**r, "pair_id": p} for r, p in zip(records, pair_ids, strict=True)]
    return {
        "format": SIDECAR_FORMAT,
        "source": {
            "file": str(hdf5.resolve()),
            "sha256": file_sha256(hdf5),
            "env_args": reader.env_args,
            "adapter": spec.family,
        },
        "episodes": records,
        "warnings": reader.warnings.lines(),
    }
