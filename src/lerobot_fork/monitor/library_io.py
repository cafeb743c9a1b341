"""A monitor library from a LeRobotDataset and the truncation table `lerobot-fork curate` wrote for it, and the
library on disk (`library.npz` with the arrays, `library.json` with everything else; written to a staging
folder and moved into place when complete).

References: the train split's successes whole and its failures' first `keep_len` frames (the safe pre-fork
prefixes, as `curate` keeps them); calibration: the held-out split's successes (pairs never in the library),
through the conformal threshold of `core.monitor.calibrate_threshold`.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from lerobot_fork.core.auto import AutoConfig, Calibration
from lerobot_fork.core.monitor import Library, MonitorConfig, build_library, calibrate_threshold
from lerobot_fork.errors import ForkError

FORMAT = "lerobot_fork.monitor_library/1"


def dataset_episodes(repo_id: str, root, table_path) -> dict:
    """{"references": [(obs, act)], "is_success": [bool], "calibration": [(obs, act)], "roles": ColumnRoles,
    "episodes": {"references": [...], "calibration": [...]}} from the dataset and its truncation table."""
    from lerobot_fork.curation.filter import load_truncation_table
    from lerobot_fork.curation.roles import column_roles
    from lerobot_fork.datasets.source import open_source_dataset
    from lerobot_fork.latent.observation_space import episode_columns

    dataset = open_source_dataset(repo_id, root, progress=False)
    table = load_truncation_table(table_path)
    if len(table) != dataset.meta.total_episodes:
        raise ForkError(f"the table lists {len(table)} episodes, the dataset has {dataset.meta.total_episodes}",
                        file=table_path)
    roles = column_roles(dataset)
    episodes = [int(e) for e in table.episode_index]
    state = episode_columns(dataset, episodes, roles.state_keys)  # {ep: [T, D]}
    act = episode_columns(dataset, episodes, roles.action_keys)  # {ep: [T, A]}
    refs, flags, calib, used = [], [], [], {"references": [], "calibration": []}
    for row in table.itertuples():
        ep, keep = int(row.episode_index), int(row.keep_len)
        if row.split == "train" and keep > 0 and row.role in ("success", "failure"):
            refs.append((state[ep][:keep], act[ep][:keep]))
            flags.append(row.role == "success")
            used["references"].append(ep)
        elif row.split == "held_out" and row.role == "success":
            calib.append((state[ep], act[ep]))
            used["calibration"].append(ep)
    if sum(flags) < 2:
        raise ForkError(f"the table's train split has {sum(flags)} successes; the library needs at least 2",
                        file=table_path)
    return {"references": refs, "is_success": flags, "calibration": calib, "roles": roles, "episodes": used}


def library_from_dataset(repo_id: str, root, table_path, config: MonitorConfig = MonitorConfig(),
                         data: dict | None = None) -> tuple:
    """(library calibrated on the held-out successes, provenance dict). data: what `dataset_episodes` returned
    for the same arguments, when the caller has read it already."""
    data = dataset_episodes(repo_id, root, table_path) if data is None else data
    roles = data["roles"]
    library = build_library(data["references"], data["is_success"], roles.continuous_action_columns,
                            roles.discrete_action_columns, config)
    if not data["calibration"]:
        raise ForkError("the table has no held-out successes to calibrate the alarm threshold on (curate with "
                        "--train-pairs to hold pairs out)", file=table_path)
    library = calibrate_threshold(library, data["calibration"])
    provenance = {"repo_id": repo_id, "root": str(root), "table": str(table_path), "episodes": data["episodes"],
                  "state_keys": list(roles.state_keys), "action_keys": list(roles.action_keys)}
    return library, provenance


def save_library(library: Library, out, provenance: dict | None = None) -> Path:
    """Write `out/library.npz` and `out/library.json` (refused if `out` exists)."""
    out = Path(out)
    if out.exists():
        raise ForkError("the output exists", file=out)
    out.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        cal = library.calibration
        np.savez(staging / "library.npz", obs=library.obs, act=library.act, lengths=library.lengths,
                 is_success=library.is_success, dir_cols=library.dir_cols, disc_cols=library.disc_cols,
                 span=library.span, obs_scale=cal.obs_scale, act_scale=cal.act_scale, unit=cal.unit,
                 dwell_scale=library.dwell_scale)
        meta = {"format": FORMAT, "threshold": library.threshold, "stall_threshold": library.stall_threshold,
                "threshold_info": library.threshold_info,
                "config": {"neighbours": library.config.neighbours, "alpha": library.config.alpha,
                           "step_cap": library.config.step_cap, "phase_bins": library.config.phase_bins,
                           "dwell_quantile": library.config.dwell_quantile,
                           "detector": library.config.detector.to_dict()},
                "calibration": {"height": cal.height, "null_pairs": cal.null_pairs,
                                "null_alarm_rate": cal.null_alarm_rate},
                "provenance": provenance or {}}
        (staging / "library.json").write_text(json.dumps(meta, indent=1, allow_nan=True))
        os.replace(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return out


def observation_keys(path, features_map: dict) -> list[str]:
    """The env observation keys whose features (through an EnvConfig's `features_map`, env key -> dataset
    feature) are the library's observation features, in the library's order."""
    state_keys = json.loads((Path(path) / "library.json").read_text())["provenance"].get("state_keys")
    if not state_keys:
        raise ForkError("the library does not name its observation features", file=Path(path) / "library.json")
    env_key = {feature: key for key, feature in features_map.items()}
    missing = [k for k in state_keys if k not in env_key]
    if missing:
        raise ForkError(f"the env has no observation for {missing[0]!r} (features_map: {features_map})",
                        file=Path(path) / "library.json", key=missing[0])
    return [env_key[k] for k in state_keys]


def load_library(path) -> Library:
    path = Path(path)
    try:
        meta = json.loads((path / "library.json").read_text())
        arrays = np.load(path / "library.npz")
    except (OSError, ValueError) as e:
        raise ForkError(f"not a monitor library ({e})", file=path) from None
    if meta.get("format") != FORMAT:
        raise ForkError(f"format {meta.get('format')!r}, expected {FORMAT!r}", file=path / "library.json")
    cfg = meta["config"]
    # a knob added to the detector after the library was saved loads at the value that was its behaviour before
    detector = AutoConfig(**{**AutoConfig.added, **{k: v for k, v in cfg["detector"].items()
                                                    if k in AutoConfig.__dataclass_fields__}})
    # a library saved before step_cap existed scored uncapped, one saved before the stall term had none: each
    # loads as it was calibrated
    config = MonitorConfig(neighbours=cfg["neighbours"], alpha=cfg["alpha"], detector=detector,
                           step_cap=float(cfg.get("step_cap", math.inf)), phase_bins=int(cfg.get("phase_bins", 0)),
                           dwell_quantile=float(cfg.get("dwell_quantile", MonitorConfig.dwell_quantile)))
    c = meta["calibration"]
    calibration = Calibration(arrays["obs_scale"], arrays["act_scale"], arrays["unit"], c["height"], c["null_pairs"],
                              c["null_alarm_rate"])
    return Library(arrays["obs"], arrays["act"], arrays["lengths"], arrays["is_success"], calibration,
                   arrays["dir_cols"], arrays["disc_cols"], arrays["span"], config, float(meta["threshold"]),
                   meta["threshold_info"],
                   arrays["dwell_scale"] if "dwell_scale" in arrays.files else np.zeros(0),
                   float(meta.get("stall_threshold", math.inf)))
