"""`curate --format robomimic`: a copy of the source RoboMimic HDF5 with truncated failure demos added and one
filter key per rule, so robomimic users train on a rule with `--filter_key <rule>` (train.data.hdf5_filter_key).

A failure a rule cuts to k frames becomes a new demo `<demo>_k<k>` (every per-step array sliced to [:k],
num_samples = k, model_file kept); demos kept whole keep their own name. A filter key lists each kept demo
once per copy (multiplicity), the source masks stay as they are.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import h5py
import numpy as np

from lerobot_fork.errors import ForkError


def write_robomimic_copy(source: Path, dest: Path, records: list[dict], lengths, curations: dict) -> Path:
    """curations: {rule: {episode_index: (keep, multiplicity)}} over the source episodes."""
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
            made = {}
            for rule, cur in curations.items():
                names = []
                for ep, (keep, mult) in sorted(cur.items()):
                    if mult == 0:
                        continue
                    demo = records[ep]["source_demo"]
                    if keep < lengths[ep]:
                        name = made.get((demo, keep)) or _truncated_demo(data, demo, int(keep))
                        made[(demo, keep)] = name
                    else:
                        name = demo
                    names += [name] * int(mult)
                key = f"mask/{rule}"
                if key in f:
                    del f[key]
                f.create_dataset(key, data=np.array([n.encode() for n in names], dtype="S"))
            data.attrs["total"] = int(sum(data[d].attrs["num_samples"] for d in data if d.startswith("demo_")))
        os.replace(tmp, dest)
    finally:
        tmp.unlink(missing_ok=True)
    return dest


def _truncated_demo(data, demo: str, keep: int) -> str:
    name = f"{demo}_k{keep}"
    src = data[demo]
    length = int(src.attrs.get("num_samples", len(src["actions"])))
    dst = data.create_group(name)
    for key, value in src.attrs.items():
        dst.attrs[key] = value
    dst.attrs["num_samples"] = keep
    dst.attrs["lerobot_fork_truncated_from"] = demo

    def copy(group_src, group_dst):
        for key, item in group_src.items():
            if isinstance(item, h5py.Group):
                copy(item, group_dst.create_group(key))
            elif item.shape and item.shape[0] == length:
                group_dst.create_dataset(key, data=item[:keep], compression=item.compression)
            else:
                group_dst.create_dataset(key, data=item[()])

    copy(src, dst)
    return name
