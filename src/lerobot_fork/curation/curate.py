"""`lerobot-fork curate`: mine the forks of a LeRobotDataset's pairs, apply a curation rule, and write the
truncation table, a curated LeRobotDataset and a report, all inside one folder that appears only when complete.

Output folder (a LeRobotDataset):
    data/, meta/ ...                           the curated frames, stats recomputed over them
    meta/lerobot_fork_curation.json            rule, miner, labels, pairing and column roles used; per curated
                                               episode its source episode, kept length and copy
    meta/lerobot_fork_roles.json               the column roles (feature:index), for the next tool
    meta/lerobot_fork.json                     (sources made by `lerobot-fork convert`) sidecar, one record per
                                               curated episode (with its source episode)
    meta/lerobot_fork_truncation.{parquet,json}  the truncation table, one row per *source* episode
    report/                                    the same table standalone, forks.csv, summary.{json,md}, plots
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from lerobot_fork import __version__
from lerobot_fork.core import FailureForks, MinerConfig, apply_rule, get_preset
from lerobot_fork.core.config import default_preset
from lerobot_fork.curation import stream
from lerobot_fork.curation.memory import release_freed_memory
from lerobot_fork.curation.pairs import pair_episodes
from lerobot_fork.curation.records import EpisodeRecords
from lerobot_fork.curation.truncation import (
    TABLE_NAME,
    keep_plan,
    truncation_table,
    truth_column,
    write_table,
)
from lerobot_fork.errors import ForkError
from lerobot_fork.provenance import code_revision

DEFAULT_FEATURES = ("timestamp", "frame_index", "episode_index", "index", "task_index")


@dataclass(frozen=True)
class CurateConfig:
    rule: str = "cop_prefix"  # cop_prefix | bc_all | bc_success | bc_success_equal_transitions | midpoint_prefix |
    #                           shuffled_prefix | global_median_prefix | mismatched_fork_prefix | late+K
    preset: str | None = None  # detector preset (core.config.PRESETS): auto, paper, ...; None: default_preset(space)
    align: str | None = None  # time | dtw; None = the preset's
    chunk: int | None = None  # H of the action chunks; None = the preset's
    future: int | None = None  # Delta of the future-state divergence; None = the preset's
    min_prefix: int | None = None  # shortest failure prefix kept; None = the preset's
    seed: int = 0  # seeds the randomized rules (shuffled, equal-transitions)
    labels: str | None = None  # labels file (CSV/JSON/parquet: episode_index, success[, pair_id]); wins over the rest
    success_from: str | None = None  # a label source by name (curation.labels); None = the first that exists
    pairing: str = "auto"  # auto | ids | initial | nearest (curation.pairs)
    max_pair_distance: float | None = None  # initial-state threshold; None = from the data (auto_pair_distance)
    on_bad_pair: str = "error"  # error | skip: a pair the miner cannot use (too short) stops, or is listed
    space: str = "state"  # state | latent | hybrid (latent needs `encoder`)
    encoder: str | None = None
    encoder_weights: str | None = None
    cameras: tuple | None = None
    device: str = "cpu"
    train_pairs: tuple | None = None  # only these pair ids enter the curated set (None = all)
    quaternion_continuity: bool = True  # state space: make the quaternion blocks (column roles) sign-continuous
    state_keys: tuple | None = None  # observation features mined; None = observation.state (+ environment_state)
    action_keys: tuple | None = None  # action features; None = action
    quaternion_columns: tuple | None = None  # 'feature:index' starts of quaternion blocks; None = from the data
    discrete_action_columns: tuple | None = None  # 'feature:index' discrete action columns; None = from the data

    def __post_init__(self):
        if self.preset is None:  # auto; auto_latent where the observations hold image latents
            object.__setattr__(self, "preset", default_preset(self.space))

    def miner(self):
        """The preset's detector config with align, chunk, future, min_prefix where given (ForkError naming a knob
        the preset's detector does not have, e.g. auto's chunk)."""
        changes = {k: v for k, v in (("align", self.align), ("chunk", self.chunk), ("future", self.future),
                                      ("min_prefix", self.min_prefix)) if v is not None}
        for name in ("chunk", "future", "min_prefix"):
            value = changes.get(name)
            if value is not None and (isinstance(value, bool) or int(value) != value):
                raise ForkError(f"{name} must be an integer, got {value!r}", key=name)
        return get_preset(self.preset, **changes)


@dataclass(frozen=True)
class CurateResult:
    output_root: Path
    table: object  # pandas DataFrame, one row per source episode
    summary: dict


def curate(repo_id: str, root: Path | None, output_repo_id: str, output_root: Path,
           config: CurateConfig = CurateConfig(), *, overwrite: bool = False, report: bool = True,
           progress: bool = True, robomimic_rules: tuple | None = None, push_to_hub: bool = False,
           source_check: bool = True, engine: str = "local", ray_address: str | None = None,
           workers: int | None = None) -> CurateResult:
    """Curate the LeRobotDataset `repo_id` (at `root`, or in lerobot's cache when root is None) into
    `output_root` (see module doc). The input is only read. robomimic_rules: also write
    `output_root/robomimic/curated.hdf5`, a copy of the source HDF5 with one filter key per rule (see
    robomimic_export; needs a dataset made by `lerobot-fork convert`); the source HDF5 must still have the
    sha256 the sidecar recorded, unless not `source_check`. push_to_hub: push the curated dataset with lerobot's
    own `LeRobotDataset.push_to_hub` once it is complete. Warnings (dtype casts, implausible values, the
    converter's) are one line each in summary["warnings"], the report and meta/lerobot_fork_curation.json.

    engine: where the reading, mining and writing run (curation.engines): "local" (this process, memory bounded
    by one batch of pairs, curation.stream) or "ray" (a pool of Ray actors on the cluster at `ray_address`, None =
    a local cluster, with `workers` actors); both give the same truncation table, metadata and frames (the ray
    engine splits the curated frames into other data files; latents agree to float tolerance)."""

    from lerobot_fork.curation.engines import make_engine
    from lerobot_fork.curation.labels import episode_labels, flag_features
    from lerobot_fork.curation.roles import MAX_DISCRETE_VALUES, PENDING, column_roles
    from lerobot_fork.datasets.episode_reader import episodes_column
    from lerobot_fork.datasets.lerobot_writer import write_lerobot_dataset
    from lerobot_fork.datasets.sidecar import SIDECAR_PATH, read_sidecar, write_sidecar
    from lerobot_fork.datasets.source import open_source_metadata

    if config.on_bad_pair not in ("error", "skip"):
        raise ForkError(f"on_bad_pair must be 'error' or 'skip', got {config.on_bad_pair!r}")
    miner = config.miner()
    config = replace(config, rule=_check_rule(config.rule))
    # the engine first: a Ray engine's workers start (their imports) while this process opens the dataset;
    # they end with the block
    with make_engine(engine, ray_address, workers) as runner:
        dataset = open_source_metadata(repo_id, root, progress=progress)  # metadata; frames one episode at a time
        release_freed_memory()  # the footers' parse (hundreds of MB for a full meta/episodes file)
        root, output_root = Path(dataset.root), Path(output_root)
        if output_root.resolve() == root.resolve() or output_root.resolve().is_relative_to(root.resolve()):
            raise ForkError("the output must not be the input dataset or lie inside it", file=output_root)
        sidecar = read_sidecar(root) if (root / SIDECAR_PATH).is_file() else None
        if sidecar is not None and len(sidecar["episodes"]) != dataset.meta.total_episodes:
            raise ForkError(f"sidecar lists {len(sidecar['episodes'])} episodes, the dataset has "
                            f"{dataset.meta.total_episodes}", file=root / SIDECAR_PATH)
        if robomimic_rules and sidecar is None:
            raise ForkError("--format robomimic needs the source HDF5 named by a `lerobot-fork convert` sidecar",
                            file=root / SIDECAR_PATH)
        warnings = list(sidecar.get("warnings", [])) if sidecar is not None else []
        if robomimic_rules:
            from lerobot_fork.curation.robomimic_export import check_source

            if source_check:
                check_source(Path(sidecar["source"]["file"]), sidecar["source"]["sha256"],
                             sidecar=root / SIDECAR_PATH)
            else:
                warnings.append(f"file {sidecar['source']['file']}: not checked against the sha256 the sidecar "
                                "recorded (--no-source-check); the robomimic export may differ from the LeRobot dataset")
        episodes = range(dataset.meta.total_episodes)
        lengths = episodes_column(dataset.meta.episodes, "length", np.int64)
        quats, quat_source = _adapter_quaternions(dataset, sidecar, config)
        roles = column_roles(dataset, state_keys=config.state_keys, action_keys=config.action_keys,
                             quaternion_columns=quats, quaternion_source=quat_source,
                             discrete_action_columns=config.discrete_action_columns, defer_discrete=True)
        flags = flag_features(dataset)  # frame-level outcome features: summarized by the scan, labelled after it
        label_args = {"labels_file": config.labels, "success_from": config.success_from, "sidecar": sidecar}
        labels = None if flags else episode_labels(dataset, **label_args)  # no frames needed: errors before any work
        features = {k: v for k, v in dataset.meta.features.items() if k not in DEFAULT_FEATURES}
        video_keys = [k for k, ft in features.items() if ft["dtype"] == "video"]
        latent = None if config.space == "state" else _latent_observations(dataset, config, progress, runner)
        frames_of = stream.EpisodeInputs(dataset, roles, config, latent)  # latent: {ep: [T, D]}
        factory = (lambda: frames_of) if runner.name == "local" else \
            stream.SourceSpec(repo_id, str(root), roles, config, None if latent is None else runner.put(latent))
        scan = stream.scan(runner, factory, frames_of, episodes, flags=flags, progress=progress,
                           max_distinct=MAX_DISCRETE_VALUES if roles.source["discrete_actions"] == PENDING else None)
        roles = roles.with_discrete(scan.discrete or ())
        labels = labels or episode_labels(dataset, **label_args, flags=scan.flags)
        calibrate_on = stream.calibration_episodes(labels, lengths, miner)
        records = EpisodeRecords.of_labels(labels, scan.first_states, sidecar)
        release_freed_memory()  # the scan's parts
        if sidecar is not None:
            _check_ground_truth(records, lengths, root / SIDECAR_PATH)
        warnings += scan.warnings
        where = labels.source if sidecar is None or labels.source != "sidecar" else root / SIDECAR_PATH
        ep_pairs = pair_episodes(records, file=where, max_distance=config.max_pair_distance, mode=config.pairing)
        if progress:
            print(f"labels: {labels.source}; pairs: {len(ep_pairs.pairs)} by {ep_pairs.source}; {roles.describe()}",
                  file=sys.stderr)

        # the initial states ([E, D] floats) were for pairing and its distances
        records.init_state, scan = None, None
        pairs = ep_pairs.pairs  # PairColumns
        short = (lengths[pairs.success] < miner.min_length) | (lengths[pairs.failure] < miner.min_length)
        skipped = {}
        for k in np.flatnonzero(short).tolist():
            pid, s, f, _ = pairs[k]
            reason = _unusable(int(lengths[s]), int(lengths[f]), miner)
            if config.on_bad_pair != "skip":
                raise ForkError(f"pair {pid} (success episode {s}, failure episode {f}): {reason}; pass "
                                "--on-bad-pair skip to list such pairs in the report instead", file=root, episode=f)
            skipped[pid] = reason
        usable = pairs[~short]
        if not len(usable):
            raise ForkError("no usable success/failure pair", file=root)
        successes = stream.read_episodes(runner, factory, calibrate_on)  # auto's null (else none)
        forks, report_forks, calibration = stream.mine_in_batches(usable, frames_of, miner, successes,
                                                                  progress=progress, engine=runner, factory=factory,
                                                                  roles=roles)  # forks: a ForkTable, usable's rows
        del successes  # up to CALIBRATION_SUCCESSES episodes' arrays (30 MB at Can size): the calibration is learnt
        release_freed_memory()  # the batches' signals and the data files' footers

        in_train = np.ones(len(usable), bool)
        if config.train_pairs is not None:
            asked = list(config.train_pairs)
            known = np.isin(np.asarray(asked, dtype=object), pairs.pair_id.astype(object))
            unknown = {p for p, ok in zip(asked, known.tolist()) if not ok}
            if unknown:
                raise ForkError(f"train pair ids not in the dataset: {sorted(unknown)[:10]}", file=root)
            in_train = np.isin(usable.pair_id, np.asarray(asked, np.int64))
        train = usable[in_train]
        train_forks = forks.take(in_train)
        held_out = pairs.pair_id[~np.isin(pairs.pair_id, train.pair_id)]
        rule_pairs = FailureForks(train.pair_id, train.success, train.failure, lengths[train.success],
                                  lengths[train.failure], train_forks.keep_len)
        curation = apply_rule(config.rule, rule_pairs, seed=config.seed, min_prefix=miner.min_prefix) \
            if len(rule_pairs) else None
        table = truncation_table(records, lengths, pairs, train_forks, curation, held_out, skipped,
                                 rule=config.rule, config_hash=miner.hash())
        summary = _summary(table, ep_pairs, skipped, miner, config, repo_id, root)
        summary.update(labels=labels.as_report(), pairing_detail=ep_pairs.as_report(), roles=roles.as_report(),
                       warnings=warnings, calibration=None if calibration is None else calibration.as_report(),
                       code_revision=code_revision())
        summary["curation_hash"] = curation_hash(summary, config, pairs)
        if table["multiplicity"].sum() == 0:
            raise ForkError(f"rule {config.rule!r} keeps no episode", file=root)

        plan = CuratedEpisodes.of(table)
        curations = None
        if robomimic_rules:
            curations = {r: _rule_curation(r, rule_pairs, records, lengths, pairs, held_out, config.seed, miner)
                         for r in robomimic_rules}
        # what the write and the files after it need is the table, the plan and the summary (and the records for
        # a sidecar's episodes): the rest of the per-episode bookkeeping goes before the write
        if sidecar is None:
            records = None
        del labels, ep_pairs, pairs, usable, forks, train, train_forks, rule_pairs, curation, held_out
        release_freed_memory()

        def frames():
            for ep, keep, _ in plan:
                yield stream.episode_frames(dataset, ep, keep, features, video_keys)

        def videos(staging: Path):
            from lerobot_fork.datasets.video_cut import write_kept_videos

            run = None if runner.name == "local" else stream.video_runner(runner, factory)  # a file per job
            return write_kept_videos(dataset, plan.kept(), staging, progress=progress, run=run)

        def publish(staging: Path):
            from lerobot_fork.curation.roles import write_roles_file

            curation_record = {"rule": config.rule, "config_hash": miner.hash(),
                               "curation_hash": summary["curation_hash"],
                               "source_repo_id": repo_id, "lerobot_fork_version": __version__,
                               "code_revision": summary["code_revision"]}
            if sidecar is not None:
                out_records = [{**sidecar["episodes"][ep], **_labelled(records[ep]), "episode_index": k,
                                "source_episode_index": ep, "keep_len": keep, "copy": c}
                               for k, (ep, keep, c) in enumerate(plan)]
                write_sidecar(staging, {**sidecar, "episodes": out_records, "curation": curation_record})
            write_json(staging / CURATION_PATH,
                       {"format": CURATION_FORMAT, **curation_record, "miner": miner.to_dict(),
                        "curate_config": _config_record(config), "calibration": summary["calibration"],
                        "labels": summary["labels"], "pairing": summary["pairing_detail"],
                        "roles": roles.as_report(), "warnings": warnings},
                       "episodes", ({"episode_index": k, "source_episode_index": ep, "keep_len": keep, "copy": c}
                                    for k, (ep, keep, c) in enumerate(plan)))
            write_roles_file(staging, quaternion_columns=roles.refs(roles.quaternion_starts, "state"),
                             discrete_action_columns=roles.refs(roles.discrete_action_columns, "action"))
            write_table(table, staging / "meta", TABLE_NAME)
            if robomimic_rules:
                from lerobot_fork.curation.robomimic_export import write_robomimic_copy

                write_robomimic_copy(Path(sidecar["source"]["file"]), staging / "robomimic" / "curated.hdf5", records,
                                     lengths, curations)
            if report:
                from lerobot_fork.curation.report import write_report

                write_report(staging / "report", table, report_forks, summary)
            else:
                write_table(table, staging / "report", "truncation")

        if runner.name == "local":
            write_lerobot_dataset(output_root, output_repo_id, dataset.meta.fps, features, _Sized(frames, len(plan)),
                                  robot_type=dataset.meta.robot_type, overwrite=overwrite, before_publish=publish,
                                  videos=videos if video_keys else None, progress=progress,
                                  metadata_buffer_size=stream.METADATA_BUFFER)
        else:
            from lerobot_fork.datasets.lerobot_writer import staged_directory

            with staged_directory(output_root, overwrite=overwrite) as staging:
                stream.write_parallel(runner, factory, dataset, staging, output_repo_id, features,
                                      plan.kept(), robot_type=dataset.meta.robot_type,
                                      progress=progress, videos=videos if video_keys else None)
                publish(staging)

    if push_to_hub:
        from lerobot_fork.curation.publish import push_curated

        push_curated(output_repo_id, output_root)
    return CurateResult(output_root, table, summary)


CURATION_FORMAT = "lerobot_fork.curation/1"
CURATION_PATH = "meta/lerobot_fork_curation.json"


class CuratedEpisodes:
    """The curated episodes in order, as arrays (24 B an episode; a tuple each costs 130): source episode, kept
    length and copy number of each. Iterating gives (episode, keep, copy) tuples of ints."""

    def __init__(self, episode: np.ndarray, keep: np.ndarray, copy: np.ndarray):
        self.episode, self.keep, self.copy = episode, keep, copy

    @classmethod
    def of(cls, table) -> CuratedEpisodes:
        """Each source episode of the truncation table `multiplicity` times, in the table's order."""
        mult = table["multiplicity"].to_numpy(np.int64)
        episode = np.repeat(table["episode_index"].to_numpy(np.int64), mult)
        first = np.repeat(np.cumsum(mult) - mult, mult)  # [N] position of each source episode's first copy
        return cls(episode, np.repeat(table["keep_len"].to_numpy(np.int64), mult), np.arange(len(episode)) - first)

    def __len__(self) -> int:
        return len(self.episode)

    def __iter__(self):
        for k in range(len(self.episode)):
            yield int(self.episode[k]), int(self.keep[k]), int(self.copy[k])

    def kept(self) -> list[tuple[int, int]]:
        """[(source episode, kept length)] of every curated episode."""
        return list(zip(self.episode.tolist(), self.keep.tolist()))


class _Sized:
    """An iterable of known length (for the writer's progress bar)."""

    def __init__(self, make, n):
        self._make, self._n = make, n

    def __len__(self):
        return self._n

    def __iter__(self):
        return iter(self._make())


def _check_ground_truth(records: EpisodeRecords, lengths, where: Path) -> None:
    """The sidecar's ground truth must lie in its episode: a fork -1 (none) or a frame, a pair id >= 0."""
    for key in ("true_fork", "command_fork"):
        for ep, value in zip(records.episode.tolist(), records.truth(key)):
            if value is not None and not (value == -1 or 0 <= value < int(lengths[ep])):
                raise ForkError(f"{value} is outside the episode (frames 0..{int(lengths[ep]) - 1}; -1 for no fork)",
                                file=where, episode=ep, key=key)
    bad = np.flatnonzero(records.has_pair_id & (records.pair_id < 0))
    if len(bad):
        ep = int(records.episode[bad[0]])
        raise ForkError(f"pair id must be >= 0, found {int(records.pair_id[bad[0]])}", file=where, episode=ep,
                        key="pair_id")


def _labelled(rec: dict) -> dict:
    return {k: rec[k] for k in ("success", "role", "pair_id")}


def _adapter_quaternions(dataset, sidecar, config):
    """Quaternion blocks of a dataset converted before the converter wrote a roles file: its adapter spec's."""
    from lerobot_fork.curation.observations import quaternion_columns
    from lerobot_fork.curation.roles import ROLES_PATH

    if config.quaternion_columns is not None:
        return config.quaternion_columns, "override"
    if sidecar is None or (Path(dataset.root) / ROLES_PATH).is_file() or config.state_keys is not None:
        return None, None
    starts = quaternion_columns(dataset, sidecar)
    return (starts, f"adapter spec {sidecar['source']['adapter']}") if starts else (None, None)


def _latent_observations(dataset, config, progress, runner) -> dict:
    """{episode: [T, D]} the encoder's latents (or hybrid state + latents) of every episode, through the full
    LeRobotDataset (the encoder decodes its cameras); on a Ray engine the frames missing from the latent cache
    are encoded by its workers (an actor pool, one GPU per actor where the device is CUDA)."""
    from lerobot_fork.latent.observation_space import episode_observations

    encode = None
    if runner.name != "local":
        spec = stream.EncodeSpec(dataset.repo_id, str(dataset.root), config.encoder, config.encoder_weights,
                                 config.device)
        encode = stream.engine_encoder(runner, spec, progress)
    return episode_observations(dataset.full(progress), episode_indices=None, space=config.space,
                                encoder=config.encoder, encoder_weights=config.encoder_weights,
                                cameras=config.cameras, device=config.device, progress=progress, encode=encode)


def _check_rule(rule: str) -> str:
    """The rule's canonical name; an unknown rule or a late+K whose K is not an integer >= 0 is a ForkError."""
    from lerobot_fork.core.rules import canonical_rule

    return canonical_rule(rule)


def write_json(path: Path, obj: dict, list_key: str | None = None, items=()) -> None:
    """`json.dump(obj, indent=1)` into `path` atomically; with `list_key`, of `{**obj, list_key: list(items)}`
    byte for byte, but encoding `items` one at a time (as a list, 200,000 episode dicts hold 50 MB)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial")
    with tmp.open("w") as f:  # json.dump writes as it encodes; dumps with indent holds every piece first
        if list_key is None:
            json.dump(obj, f, indent=1)
        else:
            if list_key in obj:
                raise ValueError(f"{list_key!r} is both in obj and the streamed key")
            head = json.dumps({**obj, list_key: []}, indent=1)  # ends in `"<list_key>": []\n}`
            f.write(head[:-len("[]\n}")])
            sep = "[\n  "
            for item in items:  # two levels deep, as json.dump indents an item of a list in a dict
                f.write(sep + json.dumps(item, indent=1).replace("\n", "\n  "))
                sep = ",\n  "
            f.write("[]\n}" if sep == "[\n  " else "\n ]\n}")
    os.replace(tmp, path)


def _rule_curation(rule, rule_pairs, records, lengths, pairs, held_out, seed, miner) -> dict:
    """{episode: (keep, multiplicity)} of `rule` over every source episode (as the truncation table has it)."""
    cur = apply_rule(rule, rule_pairs, seed=seed, min_prefix=miner.min_prefix) if len(rule_pairs) else None
    _, keep, mult = keep_plan(records, lengths, pairs, rule_pairs.pair_id, cur, held_out, rule)
    return {ep: (k, m) for ep, k, m in zip(records.episode.tolist(), keep.tolist(), mult.tolist())}


def _unusable(len_s: int, len_f: int, miner: MinerConfig) -> str | None:
    for role, n in (("success", len_s), ("failure", len_f)):
        if n < miner.min_length:
            return f"the {role} has {n} frames, fewer than chunk + future = {miner.min_length}"
    return None


def _config_record(config: CurateConfig) -> dict:
    return json.loads(json.dumps(asdict(config), default=list))


def curation_hash(summary: dict, config: CurateConfig, pairs) -> str:
    """Short sha256 of everything that decides what is curated: the detector's config, the curate config (rule,
    seed, pairing, labels, space and encoder, train pairs, quaternion continuity, roles overrides), the roles
    and labels actually used, the pairs (PairColumns, or (pair id, success, failure, ...) tuples), and what a
    self-calibrating detector learned. `config_hash` stays the detector config's own hash (what earlier records
    carry). The hashed text is `json.dumps({"config": ..., **keep, "pairs": [[str(pid), s, f], ...]},
    sort_keys=True)`; the pairs' part is encoded in pieces (as a list, a pair's list and string hold 0.2 KB)."""
    from lerobot_fork.curation.pairs import PairColumns

    keep = {k: summary[k] for k in ("miner", "roles", "calibration", "pairing") if k in summary}
    keep["labels"] = summary.get("labels", {}).get("source")
    placeholder = "\x00pairs\x00"
    blob = json.dumps({"config": _config_record(config), **keep, "pairs": placeholder}, sort_keys=True, default=str)
    head, tail = blob.split(json.dumps(placeholder))
    digest = hashlib.sha256(f"{head}[".encode())
    pairs = pairs if isinstance(pairs, PairColumns) else PairColumns.of((p[0], p[1], p[2], None) for p in pairs)
    for a in range(0, len(pairs), 10_000):
        part = pairs[a:a + 10_000]
        text = ", ".join(json.dumps([str(pid), s, f])
                         for pid, s, f in zip(part.pair_id.tolist(), part.success.tolist(), part.failure.tolist()))
        digest.update(f"{', ' if a else ''}{text}".encode())
    digest.update(f"]{tail}".encode())
    return digest.hexdigest()[:12]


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
        from lerobot_fork.evaluation.fork_accuracy import summarize_errors

        true = truth[column].astype(int).to_numpy()
        err = truth["tau_f"].astype(int).to_numpy() - true
        keep = np.minimum(truth["length"].to_numpy(), np.maximum(miner.min_prefix, truth["tau_f"].astype(int)))
        out["fork_error"] = {"truth": column, **summarize_errors(err, true, keep)}
    return json.loads(json.dumps(out))
