"""`curate --format robomimic`: a copy of the source RoboMimic HDF5 that robomimic's own loader reads
(`robomimic.utils.dataset.SequenceDataset(..., filter_by_attribute=<rule>)`, `train.data.hdf5_filter_key`), with
one filter key per rule.

robomimic 0.5 sorts the demos of a filter key by `int(name[5:])`, so every demo a key lists is named
`demo_<integer>`, and a key is a set (a name listed twice is not oversampling). Hence:
    a demo a rule keeps whole, once         listed under its own name
    a failure a rule cuts to k frames       a new demo `demo_<N>`: every per-step array sliced to [:k],
                                            num_samples = k, the other attributes and model_file kept
    the 2nd, 3rd ... copy of a demo         a new demo `demo_<N>` too (bc_success_equal_transitions)
New demos are numbered after the source's highest `demo_<N>`, in rule order, and carry
    attrs lerobot_fork_source_demo (str), lerobot_fork_keep_len (int), lerobot_fork_copy (int, 0 = first)
One (source demo, kept length, copy) is written once and shared by every rule that keeps it. The source's own
masks (train, valid, ...) stay as they are; data.attrs["total"] is recomputed over all demos.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import h5py
import numpy as np

from lerobot_fork.errors import ForkError

_DEMO = re.compile(r"demo_([0-9]+)")
SOURCE_DEMO_ATTR, KEEP_LEN_ATTR, COPY_ATTR = "lerobot_fork_source_demo", "lerobot_fork_keep_len", "lerobot_fork_copy"


def check_source(source: Path, sha256: str, *, sidecar: Path) -> None:
    """The source HDF5 must be the file the LeRobot dataset was converted from (the sidecar's sha256): else
    the export's frames would differ from the curated LeRobotDataset beside it."""
    from lerobot_fork.datasets.sidecar import file_sha256

    source = Path(source)
    if not source.is_file():
        raise ForkError(f"the source RoboMimic file named in the sidecar ({sidecar}) is not there; "
                        "--format robomimic needs it", file=source)
    found = file_sha256(source)
    if found != sha256:
        raise ForkError(f"the source HDF5 changed since it was converted (sha256 {found[:12]}..., the sidecar "
                        f"{sidecar} has {sha256[:12]}...): its export would not match the LeRobot dataset; "
                        "convert it again, or pass --no-source-check to export it anyway", file=source)


def write_robomimic_copy(source: Path, dest: Path, records: list[dict], lengths, curations: dict) -> Path:
    """curations: {rule: {episode_index: (keep, multiplicity)}} over the source episodes (module doc)."""
    source, dest = Path(source), Path(dest)
    if not source.is_file():
        raise ForkError("the source RoboMimic file named in the sidecar is not there; --format robomimic needs it",
                        file=source)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.name}.partial")
    shutil.copyfile(source, tmp)
    try:
        with h5py.File(tmp, "r+") as f:
            data = f["data"]
            numbers = [int(m.group(1)) for m in map(_DEMO.fullmatch, data.keys()) if m]
            next_number = max(numbers, default=-1) + 1
            made: dict[tuple, str] = {}  # (source demo, keep, copy) -> demo name in the copy
            for rule, cur in curations.items():
                names = []
                for ep, (keep, mult) in sorted(cur.items()):
                    demo, keep = records[ep]["source_demo"], int(keep)
                    for copy in range(int(mult)):
                        if keep == int(lengths[ep]) and copy == 0 and _DEMO.fullmatch(demo):
                            names.append(demo)
                            continue
                        if (demo, keep, copy) not in made:
                            made[(demo, keep, copy)] = name = f"demo_{next_number}"
                            next_number += 1
                            _copy_demo(data, demo, name, keep, copy, source)
                        names.append(made[(demo, keep, copy)])
                if len(set(names)) != len(names):  # cannot happen by construction; robomimic would misread it
                    raise ForkError(f"filter key {rule!r} lists a demo twice", file=dest, key=f"mask/{rule}")
                key = f"mask/{rule}"
                if key in f:
                    del f[key]
                f.create_dataset(key, data=np.array([n.encode() for n in names], dtype="S"))
            data.attrs["total"] = int(sum(int(data[d].attrs["num_samples"]) for d in data if _DEMO.fullmatch(d)))
        os.replace(tmp, dest)
    finally:
        tmp.unlink(missing_ok=True)
    return dest


def _copy_demo(data: h5py.Group, demo: str, name: str, keep: int, copy: int, source: Path) -> None:
    """data/<name>: the first `keep` frames of data/<demo>, with its attributes and the module doc's three."""
    src = data.get(demo)
    if not isinstance(src, h5py.Group):
        raise ForkError("demo named in the sidecar is not in the source file", file=source, episode=demo,
                        key=f"data/{demo}")
    length = int(np.asarray(src.attrs.get("num_samples", len(src["actions"]))))
    dst = data.create_group(name)
    for key, value in src.attrs.items():
        dst.attrs[key] = value
    dst.attrs["num_samples"] = keep
    dst.attrs[SOURCE_DEMO_ATTR] = demo
    dst.attrs[KEEP_LEN_ATTR] = keep
    dst.attrs[COPY_ATTR] = copy

    def fill(group_src, group_dst):
        for key, item in group_src.items():
            if isinstance(item, h5py.Group):
                fill(item, group_dst.create_group(key))
            elif item.shape and item.shape[0] == length:  # per-step arrays [T, ...]
                group_dst.create_dataset(key, data=item[:keep], compression=item.compression)
            else:
                group_dst.create_dataset(key, data=item[()])

    fill(src, dst)
