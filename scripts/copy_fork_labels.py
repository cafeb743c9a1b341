"""Copy lerobot-fork's labels (per demo: role, pair id, failure mode, true and command fork; the file's generator
record and code revision) from a generated RoboMimic HDF5 into a file derived from it by robomimic's own
`dataset_states_to_obs.py`, which keeps only `model_file` and `num_samples` per demo. Demos are matched by name
and must have the same number of samples. The output file is changed in place.

    .venv/bin/python scripts/copy_fork_labels.py SOURCE.hdf5 DERIVED.hdf5
"""

from __future__ import annotations

import sys

import h5py


def copy_labels(source: str, derived: str) -> int:
    with h5py.File(source, "r") as src, h5py.File(derived, "r+") as dst:
        for name, attr in src["data"].attrs.items():
            if name.startswith("lerobot_fork_"):
                dst["data"].attrs[name] = attr
        for demo in src["data"]:
            if demo not in dst["data"]:
                raise SystemExit(f"{derived}: no {demo} (derived from {source})")
            a, b = src["data"][demo], dst["data"][demo]
            if a.attrs["num_samples"] != b.attrs["num_samples"]:
                raise SystemExit(f"{derived}: {demo} has {b.attrs['num_samples']} samples, the source "
                                 f"{a.attrs['num_samples']}")
            for name, attr in a.attrs.items():
                if name.startswith("lerobot_fork_"):
                    b.attrs[name] = attr
        return len(src["data"])


if __name__ == "__main__":
    print(f"labels of {copy_labels(sys.argv[1], sys.argv[2])} demos copied into {sys.argv[2]}")
