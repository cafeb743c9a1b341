"""`lerobot-fork curate`: mine the forks of a LeRobotDataset's pairs, apply a curation rule, and write the
truncation table, a curated LeRobotDataset and a report, all inside one folder that appears only when complete.

Output folder (a LeRobotDataset):
    data/, meta/ ...                           the curated frames, stats recomputed over them
    meta/lerobot_fork.json                     sidecar, one record per curated episode (with its source episode)
    meta/lerobot_fork_truncation.{parquet,json}  the truncation table, one row per *source* episode
    report/                                    the same table standalone, forks.csv, summary.{json,md}, plots
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lerobot_fork import __version__
from lerobot_fork.core import FailureFork, MinerConfig, apply_rule, get_preset, mine_pairs
from lerobot_fork.curation.pairs import pair_episodes
from lerobot_fork.curation.truncation import (
    TABLE_NAME,
    keep_plan,
    to_frame,
    truncation_rows,
    truth_column,
    write_table,
)
from lerobot_fork.errors import ForkError

DEFAULT_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")


@dataclass(frozen=True)
class CurateConfig:
    rule: str = "cop_prefix"  # cop_prefix | bc_all | bc_success | bc_success_equal_transitions | midpoint_prefix |
    #                           shuffled_prefix | global_median_prefix | mismatched_fork_prefix | late+K
    preset: str = "paper"  # miner preset (lerobot_fork.core.config.PRESETS)
    align: str | None = None  # time | dtw; None = the preset's
    seed: int = 0  # seeds the randomized rules (shuffled, equal-transitions)
    max_pair_distance: float = 1e-6  # initial-state distance above which episodes are unpaired
    on_bad_pair: str = "error"  # error | skip: a pair the miner cannot use (too short) stops, or is listed
    space: str = "state"  # state | latent | hybrid (latent needs `encoder`)
    encoder: str | None = None
    encoder_weights: str | None = None
    cameras: tuple | None = None
    device: str = "cpu"
    train_pairs: tuple | None = None  # only these pair ids enter the curated set (None = all)
    quaternion_continuity: bool = True  # state space: make the adapter's quaternion blocks sign-continuous

    def miner(self) -> MinerConfig:
        config = get_preset(self.preset)
        return config.replace(align=self.align) if self.align else config


@dataclass(frozen=True)
class CurateResult:
    output_root: Path
    table: object  # pandas DataFrame, one row per source episode
    summary: dict


def curate(repo_id: str, root: Path, output_repo_id: str, output_root: Path, config: CurateConfig = CurateConfig(),
           *, overwrite: bool = False, report: bool = True, progress: bool = True,
           robomimic_rules: tuple | None = None) -> CurateResult:
    """Curate the local LeRobotDataset at `root` into `output_root` (see module doc). The input is only read.
    robomimic_rules: also write `output_root/robomimic/curated.hdf5`, a copy of the source HDF5 with one filter
    key per rule (see robomimic_export)."""

    from lerobot_fork.curation.observations import mining_arrays
    from lerobot_fork.datasets.lerobot_writer import write_lerobot_dataset
    from lerobot_fork.datasets.sidecar import read_sidecar, write_sidecar
    from lerobot_fork.latent.observation_space import open_dataset

    root, output_root = Path(root), Path(output_root)
    if output_root.resolve() == root.resolve() or output_root.resolve().is_relative_to(root.resolve()):
        raise ForkError("the output must not be the input dataset or lie inside it", file=output_root)
    if config.on_bad_pair not in ("error", "skip"):
        raise ForkError(f"on_bad_pair must be 'error' or 'skip', got {config.on_bad_pair!r}")
    miner = config.miner()
    dataset = open_dataset(root, repo_id)
    sidecar = read_sidecar(root)
    records = sidecar["episodes"]
    if len(records) != dataset.meta.total_episodes:
        raise ForkError(f"sidecar lists {len(records)} episodes, the dataset has {dataset.meta.total_episodes}",
                        file=root / "meta" / "lerobot_fork.json")
    lengths = np.asarray(dataset.meta.episodes["length"], np.int64)
    ep_pairs = pair_episodes(records, file=root / "meta" / "lerobot_fork.json",
                             max_distance=config.max_pair_distance)

    obs, act = mining_arrays(dataset, sidecar, space=config.space, encoder=config.encoder,
                             encoder_weights=config.encoder_weights, cameras=config.cameras, device=config.device,
                             quaternion_continuity=config.quaternion_continuity, progress=progress)
    usable, skipped = [], {}
    for pid, s, f, dist in ep_pairs.pairs:
        reason = _unusable(obs[s], obs[f], miner)
        if reason is None:
            usable.append((pid, s, f, dist))
        elif config.on_bad_pair == "skip":
            skipped[pid] = reason
        else:
            raise ForkError(f"pair {pid} (success episode {s}, failure episode {f}): {reason}; pass "
                            "--on-bad-pair skip to list such pairs in the report instead", file=root, episode=f)
    if not usable:
        raise ForkError("no usable success/failure pair", file=root)
    forks_batch = mine_pairs([(obs[s], act[s], obs[f], act[f]) for _, s, f, _ in usable], miner,
                             [pid for pid, *_ in usable])
    forks = {pid: forks_batch[k] for k, (pid, *_) in enumerate(usable)}

    train = set(forks) if config.train_pairs is None else set(config.train_pairs) & set(forks)
    unknown = set(config.train_pairs or ()) - {pid for pid, *_ in ep_pairs.pairs}
    if unknown:
        raise ForkError(f"train pair ids not in the dataset: {sorted(unknown)[:10]}", file=root)
    held_out = {pid for pid, *_ in ep_pairs.pairs} - train
    rule_pairs = [FailureFork(pid, s, f, int(lengths[s]), int(lengths[f]), forks[pid].keep_len)
                  for pid, s, f, _ in usable if pid in train]
    curation = apply_rule(config.rule, rule_pairs, seed=config.seed, min_prefix=miner.min_prefix).as_dict() \
        if rule_pairs else {}
    rows = truncation_rows(records, lengths, ep_pairs.pairs, {p: forks[p] for p in train}, curation, held_out,
                           skipped, rule=config.rule, config_hash=miner.hash())
    table = to_frame(rows)
    summary = _summary(table, ep_pairs, skipped, miner, config, repo_id, root)
    if table["multiplicity"].sum() == 0:
        raise ForkError(f"rule {config.rule!r} keeps no episode", file=root)

    features = {k: v for k, v in dataset.meta.features.items() if k not in DEFAULT_FEATURES}
    plan = [(int(r.episode_index), int(r.keep_len), c) for r in table.itertuples() for c in range(int(r.multiplicity))]
    out_records = []

    def episodes():
        for new_index, (ep, keep, copy) in enumerate(tqdm(plan, desc="write curated episodes", unit="episode",
                                                          disable=not progress)):
            out_records.append({**records[ep], "episode_index": new_index, "source_episode_index": ep,
                                "keep_len": keep, "copy": copy})
            yield _episode_frames(dataset, ep, keep, features)

    def publish(staging: Path):
        write_sidecar(staging, {**sidecar, "episodes": out_records,
                                "curation": {"rule": config.rule, "config_hash": miner.hash(),
                                             "source_repo_id": repo_id, "lerobot_fork_version": __version__}})
        write_table(table, staging / "meta", TABLE_NAME)
        if robomimic_rules:
            from lerobot_fork.curation.robomimic_export import write_robomimic_copy

            curations = {r: _rule_curation(r, rule_pairs, records, lengths, ep_pairs.pairs, held_out, config.seed,
                                           miner) for r in robomimic_rules}
            write_robomimic_copy(Path(sidecar["source"]["file"]), staging / "robomimic" / "curated.hdf5", records,
                                 lengths, curations)
        if report:
            from lerobot_fork.curation.report import write_report

            write_report(staging / "report", table, forks, summary, records)
        else:
            write_table(table, staging / "report", "truncation")

    write_lerobot_dataset(output_root, output_repo_id, dataset.meta.fps, features, episodes(),
                          robot_type=dataset.meta.robot_type, overwrite=overwrite, before_publish=publish)
    return CurateResult(output_root, table, summary)


def _rule_curation(rule, rule_pairs, records, lengths, pairs, held_out, seed, miner) -> dict:
    """{episode: (keep, multiplicity)} of `rule` over every source episode (as the truncation table has it)."""
    cur = apply_rule(rule, rule_pairs, seed=seed, min_prefix=miner.min_prefix).as_dict() if rule_pairs else {}
    plan = keep_plan(records, lengths, pairs, {p.pair_id for p in rule_pairs}, cur, held_out, rule)
    return {ep: (keep, mult) for ep, (_, keep, mult) in plan.items()}


def _unusable(obs_s, obs_f, miner: MinerConfig) -> str | None:
    for role, o in (("success", obs_s), ("failure", obs_f)):
        if len(o) < miner.min_length:
            return f"the {role} has {len(o)} frames, fewer than chunk + future = {miner.min_length}"
    return None


def _episode_frames(dataset, ep: int, keep: int, features: dict) -> dict:
    start = int(dataset.meta.episodes["dataset_from_index"][ep])
    rows = dataset.hf_dataset.with_format("numpy")[start:start + keep]
    frames = {}
    for key, ft in features.items():
        values = rows[key]
        if ft["dtype"] in ("image", "video"):
            values = np.stack([np.asarray(v) for v in values])
            if values.ndim == 4 and values.shape[1] in (1, 3) and values.shape[-1] not in (1, 3):
                values = np.moveaxis(values, 1, -1)
        frames[key] = np.asarray(values)
    task_index = int(np.asarray(rows["task_index"])[0])
    frames["task"] = dataset.meta.tasks.index[task_index]
    return frames


def _summary(table, ep_pairs, skipped, miner, config, repo_id, root) -> dict:
    fail = table[(table.role == "failure") & (table.split == "train")]
    failed_total = int(fail["length"].sum())
    kept = int((fail["keep_len"] * fail["multiplicity"]).sum())
    fork_time = fail["fork_time"].astype(float)
    out = {
        "source": {"repo_id": repo_id, "root": str(Path(root).resolve())},
        "rule": config.rule, "preset": config.preset, "space": config.space, "seed": config.seed,
        "miner": miner.to_dict(), "config_hash": miner.hash(), "lerobot_fork_version": __version__,
        "pairing": ep_pairs.source, "pairs": len(ep_pairs.pairs), "train_pairs": len(fail),
        "unpaired": [{"episode": int(e), "role": r, "reason": why} for e, r, why in ep_pairs.unpaired],
        "skipped_pairs": [{"pair_id": int(p), "reason": why} for p, why in sorted(skipped.items())],
        "episodes_in": len(table), "episodes_out": int(table["multiplicity"].sum()),
        "frames_in": int(table["length"].sum()), "frames_out": int((table.keep_len * table.multiplicity).sum()),
        "failed_transitions": failed_total, "kept_failed_transitions": kept,
        "kept_fraction_of_failed": kept / failed_total if failed_total else None,
        "median_fork_time": float(fork_time.median()) if len(fork_time) else None,
        "fallback_rate": float(fail["fallback"].astype(float).mean()) if len(fail) else None,
    }
    column = truth_column(fail)
    truth = fail.dropna(subset=[column, "tau_f"])
    truth = truth[truth[column] >= 0]
    if len(truth):
        err = (truth["tau_f"].astype(int) - truth[column].astype(int)).to_numpy()
        out["fork_error"] = {"truth": column, "pairs": len(err), "median_abs": float(np.median(np.abs(err))),
                             "mean_abs": float(np.mean(np.abs(err))), "within_4": float(np.mean(np.abs(err) <= 4)),
                             "within_8": float(np.mean(np.abs(err) <= 8)), "max_abs": int(np.abs(err).max())}
    return json.loads(json.dumps(out))
