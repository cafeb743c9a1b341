"""Dataset adapters: RoboMimic HDF5 reader, fast LeRobotDataset v3.0 writer, per-episode sidecar.

Names are loaded on first use, so importing `lerobot_fork.datasets.sidecar` does not import lerobot.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "convert_robomimic": "robomimic_convert",
    "write_lerobot_dataset": "lerobot_writer",
    "staged_directory": "lerobot_writer",
    "RobomimicReader": "robomimic_reader",
    "SourceEpisode": "robomimic_reader",
    "AdapterSpec": "adapter_spec",
    "load_adapter_spec": "adapter_spec",
    "available_adapters": "adapter_spec",
    "write_sidecar": "sidecar",
    "read_sidecar": "sidecar",
    "episode_table": "sidecar",
}
__all__ = [
    "AdapterSpec",
    "RobomimicReader",
    "SourceEpisode",
    "available_adapters",
    "convert_robomimic",
    "episode_table",
    "load_adapter_spec",
    "read_sidecar",
    "staged_directory",
    "write_lerobot_dataset",
    "write_sidecar",
]


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
