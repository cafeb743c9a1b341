"""The streaming parts of `curate`: memory bounded by one batch of pairs, whatever the number of episodes.

Three passes over the source, each reading one episode's rows at a time (`datasets.episode_reader`):
    scan    every episode's rows once: the first frame (initial state, for pairing), the value checks (NaN/inf
            is an error, implausible values a warning), the frame-level outcome flags (`next.success`,
            `next.reward`) for the labels, and each action column's distinct values (at most a few) for the
            discrete-column inference; then the successes the `auto` detector calibrates on (at most
            `CALIBRATION_SUCCESSES`, spread evenly over the successes) are read again
    mine    the usable pairs in batches of `MINE_BATCH` with one calibration; per pair only the fork's scalars
            are kept (a `ForkTable` row), and the full signals of the first `REPORT_PAIRS` pairs for the report
    write   each curated episode's kept frames, read and handed to the writer one at a time
What grows with the dataset is bookkeeping, as arrays: per episode the truncation table, the labels, the first
frames (let go once paired); per pair the pairs (`pairs.PairColumns`), the forks' scalars (`ForkTable`) and
the rule's pairs (`FailureForks`).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_fork.errors import ForkError

CALIBRATION_SUCCESSES = 1000  # the null of `auto`: this many successes at most (it compares each with its nearest)
MINE_BATCH = 512  # pairs mined per call
SCAN_PART = 2000  # episodes per scan job
WRITE_PART = 1000  # curated episodes per data file written by a parallel part
# episodes per meta/episodes row group of the local engine's output (lerobot's metadata_buffer_size; the parallel
# parts write one group per part): lerobot's 10 would hold 88 KB a group in the open writer, 280 MB per file
METADATA_BUFFER = WRITE_PART
REPORT_PAIRS = 1000  # pairs whose signals the report's curves choose from


@dataclass(frozen=True)
class Scan:
    first_states: np.ndarray  # [E, D] float64 first frame of the mined state columns, row k: the k-th episode
    #                           scanned (curate scans every episode in order: row e is episode e)
    warnings: list  # one line each
    flags: dict  # {feature: [E] float64} row k as first_states: next.success 1.0 where any frame is true;
    #              next.reward: the last
    discrete: list | None  # action columns with at most `max_distinct` values (None: not asked)


@dataclass
class ScanPart:
    first_states: np.ndarray  # [n, D] of the part's episodes
    checks: tuple  # (state Warnings, action Warnings)
    flags: dict  # {feature: [n] float64} of the part's episodes
    distinct: dict | None  # {action column: its distinct values}, columns past the cap dropped


@dataclass(frozen=True)
class SourceSpec:
    """How a worker opens the source itself (small and picklable). latent: the object-store reference of the
    mined observations {episode: [T, D]} when they are latents (`RayEngine.put`), fetched once per worker."""

    repo_id: str
    root: str
    roles: object  # ColumnRoles
    config: object  # CurateConfig
    latent: object = None

    def __call__(self) -> EpisodeInputs:
        from lerobot_fork.curation.memory import release_freed_memory
        from lerobot_fork.datasets.source import open_source_metadata

        latent = None
        if self.latent is not None:
            import ray

            latent = ray.get(self.latent)
        dataset = open_source_metadata(self.repo_id, self.root, progress=False)
        release_freed_memory()  # each worker parses the metadata footers too
        return EpisodeInputs(dataset, self.roles, self.config, latent)

    def key(self) -> tuple:
        """What tells two specs apart (an object reference compares by its id)."""
        import pickle

        return (self.repo_id, self.root, pickle.dumps((self.roles, self.config)),
                None if self.latent is None else self.latent.hex())


@dataclass(frozen=True)
class EncodeSpec:
    """How a worker opens the full source (its cameras) and builds the frozen encoder, to encode episodes."""

    repo_id: str
    root: str
    encoder: str
    encoder_weights: str | None
    device: str

    def __call__(self):
        from lerobot_fork.latent.encoders import get_encoder
        from lerobot_fork.latent.observation_space import open_dataset

        return open_dataset(self.root, self.repo_id), get_encoder(self.encoder, weights=self.encoder_weights,
                                                                  device=self.device)


ENCODE_PART = 50  # episodes per encode job


def _encode_job(context, item) -> dict:
    from lerobot_fork.latent.encode import encode_camera

    dataset, encoder = context
    episodes, camera, batch_size, l2_normalize = item
    return encode_camera(dataset, encoder, episodes, camera, batch_size=batch_size, l2_normalize=l2_normalize,
                         progress=False).latents


def engine_encoder(engine, spec: EncodeSpec, progress: bool = True):
    """An `encode(episodes, camera, batch_size, l2_normalize) -> {episode: [T, Z]}` for
    `latent.observation_space.latent_observations` that encodes parts of ENCODE_PART episodes on `engine`'s
    workers (one GPU each where the device is CUDA), in order."""
    from tqdm import tqdm

    from lerobot_fork.curation.engines import chunks

    gpus = 1 if str(spec.device).startswith("cuda") else 0

    def encode(episodes, camera, batch_size, l2_normalize) -> dict:
        episodes = list(episodes)
        items = [(episodes[r.start:r.stop], camera, batch_size, l2_normalize)
                 for r in chunks(len(episodes), ENCODE_PART)]
        out = {}
        with tqdm(total=len(episodes), desc=f"encode {camera}", unit="episode", disable=not progress) as bar:
            for part, item in zip(engine.imap(spec, _encode_job, items, desc="encode", gpus=gpus), items):
                out.update(part)
                bar.update(len(item[0]))
        return out

    return encode


class EpisodeInputs:
    """What the miner reads of one episode: (obs [T, D], act [T, A]) float64, obs the mined observations
    (state columns made sign-continuous in their quaternion blocks, or the precomputed latents)."""

    def __init__(self, dataset, roles, config, latent: dict | None = None):
        self.dataset, self.roles, self.config, self.latent = dataset, roles, config, latent
        self.reader = dataset.episode_reader
        self._widths = [[int(np.prod(dataset.meta.features[k]["shape"])) for k in keys]
                        for keys in (roles.state_keys, roles.action_keys)]

    def raw(self, ep: int) -> tuple[np.ndarray, np.ndarray]:
        """(state [T, D], action [T, A]) float64 as stored."""
        rows = self.reader.table(ep, [*self.roles.state_keys, *self.roles.action_keys])
        return (self.reader.columns(ep, self.roles.state_keys, rows=rows),
                self.reader.columns(ep, self.roles.action_keys, rows=rows))

    def observations(self, ep: int, state: np.ndarray) -> np.ndarray:
        from lerobot_fork.core.quaternions import continuous_quaternions

        if self.latent is not None:
            return self.latent[ep]
        if self.config.quaternion_continuity and self.roles.quaternion_starts:
            return continuous_quaternions(state, list(self.roles.quaternion_starts))
        return state

    def __call__(self, ep: int) -> tuple[np.ndarray, np.ndarray]:
        state, act = self.raw(ep)
        return self.observations(ep, state), act

    def scan_part(self, episodes, flags=(), max_distinct: int | None = None) -> ScanPart:
        """Read `episodes`: first frames, value checks, the outcome `flags` features (Scan.flags) and, with
        `max_distinct`, each action column's distinct values up to that many."""
        from lerobot_fork.curation.labels import SUCCESS_FEATURE
        from lerobot_fork.curation.roles import merge_distinct
        from lerobot_fork.datasets.plausibility import Warnings

        episodes = list(episodes)
        first = np.empty((len(episodes), sum(self._widths[0])))  # [n, D]: rows copied, keeping no episode alive
        checks, found = (Warnings(), Warnings()), {key: np.empty(len(episodes)) for key in flags}
        distinct = None if max_distinct is None else {j: np.empty(0) for j in range(sum(self._widths[1]))}
        for k, ep in enumerate(episodes):
            rows = self.reader.table(ep)  # every column decoded: a damaged file is named here
            state = self.reader.columns(ep, self.roles.state_keys, rows=rows)
            act = self.reader.columns(ep, self.roles.action_keys, rows=rows)
            self._check(ep, state, self.roles.state_keys, self._widths[0], checks[0])
            self._check(ep, act, self.roles.action_keys, self._widths[1], checks[1])
            first[k] = state[0]
            for key in flags:
                values = self.reader.columns(ep, [key], rows=rows).reshape(-1)  # [T]
                if not np.all(np.isfinite(values)):
                    raise ForkError("holds NaN or inf", file=self.reader.path(ep), episode=ep, key=key)
                found[key][k] = float(np.any(values != 0)) if key == SUCCESS_FEATURE else float(values[-1])
            if distinct is not None:
                distinct = merge_distinct(distinct, {j: act[:, j] for j in distinct}, max_distinct)
        return ScanPart(first, checks, found, distinct)

    def dtype_lines(self) -> tuple[list, list]:
        """Warnings for mined features stored in a narrow dtype: (state lines, action lines)."""
        from lerobot_fork.datasets.plausibility import Warnings

        out = []
        for keys in (self.roles.state_keys, self.roles.action_keys):
            found = Warnings()
            for key in keys:
                dtype = self.dataset.meta.features[key]["dtype"]
                if dtype not in ("float32", "float64"):
                    found.add("dtype", f"float feature stored as {dtype}, cast to float64 for mining",
                              file=Path(self.dataset.root) / "data", key=key)
            out.append(found.lines())
        return tuple(out)

    def _check(self, ep, values, keys, widths, found):
        where = Path(self.dataset.root) / "data"
        start = 0
        for key, width in zip(keys, widths):
            part = values[:, start:start + width]  # [T, width] float64
            start += width
            if not np.all(np.isfinite(part)):
                frame = int(np.argwhere(~np.isfinite(part))[0][0])
                raise ForkError(f"NaN/inf values, first at frame {frame}", file=where, episode=ep, key=key)
            found.check(where, ep, key, part)


def _scan_job(inputs: EpisodeInputs, item) -> ScanPart:
    episodes, flags, max_distinct = item
    return inputs.scan_part(episodes, flags, max_distinct)


def scan(engine, factory, inputs: EpisodeInputs, episodes, *, flags=(), max_distinct: int | None = None,
         part: int | None = None, progress: bool = True) -> Scan:
    """Every episode read once (module doc), in parts of `part` episodes (None: SCAN_PART) on `engine`; `flags`:
    the outcome features to summarize, `max_distinct`: find the action columns with at most that many values."""
    from tqdm import tqdm

    from lerobot_fork.curation.engines import chunks
    from lerobot_fork.curation.roles import merge_distinct

    episodes, flags = episodes if isinstance(episodes, range) else list(episodes), tuple(flags)  # ranges slice
    items = [(episodes[r.start:r.stop], flags, max_distinct)
             for r in chunks(len(episodes), SCAN_PART if part is None else part)]
    first, checks, found = [], None, {key: [] for key in flags}
    distinct = None if max_distinct is None else {j: np.empty(0) for j in range(sum(inputs._widths[1]))}
    with tqdm(total=len(episodes), desc="scan", unit="episode", disable=not progress) as bar:
        for result, (eps, *_) in zip(engine.imap(factory, _scan_job, items, desc="scan"), items):
            first.append(result.first_states)
            for key in flags:
                found[key].append(result.flags[key])
            checks = result.checks if checks is None else tuple(a.merge(b) for a, b in zip(checks, result.checks))
            if distinct is not None:
                distinct = merge_distinct(distinct, result.distinct, max_distinct)
            bar.update(len(eps))
    dtype = inputs.dtype_lines()
    lines = dtype[0] + (checks[0].lines() if checks else []) + dtype[1] + (checks[1].lines() if checks else [])
    first = np.concatenate(first) if first else np.empty((0, sum(inputs._widths[0])))
    found = {key: np.concatenate(parts) if parts else np.empty(0) for key, parts in found.items()}
    return Scan(first, lines, found, None if distinct is None else sorted(distinct))


def calibration_episodes(labels, lengths, miner, limit: int | None = None) -> list[int]:
    """The successes `auto` calibrates on: every success long enough to mine, in episode order, or `limit` of
    them evenly spread over that order (the null's quantiles need hundreds, not all). Other detectors: none."""
    if getattr(miner, "detector", None) != "auto":
        return []
    limit = CALIBRATION_SUCCESSES if limit is None else limit
    eligible = np.flatnonzero(labels.success & (np.asarray(lengths) >= miner.min_length)).tolist()
    if len(eligible) <= limit:
        return eligible
    picks = np.unique(np.round(np.linspace(0, len(eligible) - 1, limit)).astype(np.int64))
    return [eligible[k] for k in picks]


def _mine_job(inputs: EpisodeInputs, item):
    """Mine one batch of pairs (PairColumns): (calibration, their ForkTable, {pair_id: PairFork} of `report_ids`).
    The action roles travel with the item (the scan may have inferred the discrete columns after the workers
    were started)."""
    from lerobot_fork.core.detectors import mine
    from lerobot_fork.core.forks import ForkTable

    part, miner, successes, calibration, report_ids, (continuous, discrete) = item
    pairs = [(*inputs(s), *inputs(f)) for _, s, f, _ in part]
    found = mine(pairs, miner, part.pair_id.tolist(), continuous_actions=continuous,
                 discrete_actions=discrete, successes=successes, calibration=calibration)
    report = {pid: found[k].copy() for k, pid in enumerate(part.pair_id.tolist()) if pid in report_ids}
    return found.calibration, ForkTable.of(found), report


def mine_in_batches(usable, inputs: EpisodeInputs, miner, successes, *, batch: int | None = None,
                    report_pairs: int | None = None, progress: bool = True, engine=None, factory=None, roles=None):
    """Mine `usable` (PairColumns, or [(pair_id, success ep, failure ep, distance)]) in batches with one
    calibration, learnt here first from `successes` [(obs, act)] when the detector calibrates, then every batch
    on `engine` (None: here too). Returns (the ForkTable of the pairs, row k usable's k-th pair; {pair_id:
    PairFork} of the first `report_pairs` pairs; the calibration or None). The action roles are `roles'` (None:
    `inputs.roles`)."""
    from tqdm import tqdm

    from lerobot_fork.core.detectors import calibration_of
    from lerobot_fork.core.forks import ForkTable
    from lerobot_fork.curation.engines import LocalEngine
    from lerobot_fork.curation.pairs import PairColumns

    usable = PairColumns.of(usable)
    batch = MINE_BATCH if batch is None else batch
    report_pairs = REPORT_PAIRS if report_pairs is None else report_pairs
    report_ids = set(usable.pair_id[:report_pairs].tolist())
    # Pairs grouped by the (unordered) pair of data files holding their two episodes, so that each group is read
    # with two files open; a log whose pairs lie in different files then reopens about files**2 / 2 of them.
    rank = getattr(getattr(inputs, "reader", None), "file_rank", None)
    if rank is not None:
        a, b = rank(usable.success), rank(usable.failure)
        order = np.lexsort((usable.pair_id, np.maximum(a, b), np.minimum(a, b)))
    else:
        order = np.arange(len(usable))
    parts = [usable[order[a:a + batch]] for a in range(0, len(order), batch)]
    roles = inputs.roles if roles is None else roles
    actions = (roles.continuous_action_columns, roles.discrete_action_columns)
    calibration = calibration_of(miner, successes, *actions)
    found, report = [], {}
    engine, factory = (LocalEngine(), lambda: inputs) if engine is None else (engine, factory)
    items = [(part, miner, None, calibration, report_ids & set(part.pair_id.tolist()), actions) for part in parts]
    with tqdm(total=len(usable), desc="mine", unit="pair", disable=not progress) as bar:
        for (_, table, forks), part in zip(engine.imap(factory, _mine_job, items, desc="mine"), parts):
            found.append(table)
            report.update(forks)
            bar.update(len(part))
    forks = ForkTable.concat(found)
    rows = forks.rows(usable.pair_id)
    if (rows < 0).any():
        raise ForkError(f"pair {int(usable.pair_id[np.argmax(rows < 0)])} was not mined")
    forks = forks.take(rows)  # in the pairs' order, whatever the mining order was
    report = {pid: report[pid] for pid in usable.pair_id.tolist() if pid in report}
    return forks, report, calibration


def _read_job(inputs: EpisodeInputs, episodes) -> list:
    return [inputs(e) for e in episodes]


def read_episodes(engine, factory, episodes, part: int = 100) -> list:
    """[(obs, act)] of `episodes` (what the miner reads), in order, read in parts of `part` on `engine`."""
    from lerobot_fork.curation.engines import chunks

    episodes = list(episodes)
    items = [episodes[r.start:r.stop] for r in chunks(len(episodes), part)]
    return [x for result in engine.imap(factory, _read_job, items, desc="read") for x in result]


def _write_job(inputs: EpisodeInputs, item) -> list[dict]:
    from lerobot_fork.datasets.parallel_writer import write_part

    staging, layout, part, plan, first_episode, first_index, videos = item
    frames = (episode_frames(inputs.dataset, ep, keep, layout.features) for ep, keep in plan)
    return write_part(Path(staging), layout, part, frames, first_episode, first_index, videos)


def write_parallel(engine, factory, dataset, staging: Path, repo_id: str, features: dict, plan, *,
                   part: int | None = None, robot_type=None, progress: bool = True, videos=None) -> None:
    """The curated frames of `plan` [(source episode, keep)] as a LeRobotDataset at `staging`, written in parts
    of `part` episodes on `engine` (datasets.parallel_writer). videos: `videos(staging)` writes the video files
    (video_cut.write_kept_videos, one job per source file: `video_runner`) and returns one entry per curated
    episode."""
    from tqdm import tqdm

    from lerobot_fork.datasets.episode_reader import episodes_column
    from lerobot_fork.datasets.parallel_writer import Finisher, prepare

    part = WRITE_PART if part is None else part
    tasks_of = episodes_column(dataset.meta.episodes, "tasks")
    meta, layout = prepare(staging, repo_id, dataset.meta.fps, features,
                           [tasks_of[ep][0] for ep, _ in plan], robot_type=robot_type)
    cut = None if videos is None else list(videos(staging))  # one EpisodeVideos per curated episode
    if cut is not None and len(cut) != len(plan):
        raise ForkError(f"videos made for {len(cut)} of {len(plan)} episodes", file=staging)
    items, first_index = [], 0
    for k, a in enumerate(range(0, len(plan), part)):
        items.append((str(staging), layout, k, plan[a:a + part], a, first_index,
                      None if cut is None else cut[a:a + part]))
        first_index += sum(keep for _, keep in plan[a:a + part])
    finisher = Finisher(staging, meta)
    with tqdm(total=len(plan), desc="write", unit="episode", disable=not progress) as bar:
        for result in engine.imap(factory, _write_job, items, desc="write"):  # in part order
            finisher.add(result)
            bar.update(len(result))
    finisher.close()


def _video_job(inputs: EpisodeInputs, unit):
    from lerobot_fork.datasets.video_cut import cut_unit

    return cut_unit(inputs.dataset.meta, unit)


def video_runner(engine, factory):
    """`run` for video_cut.write_kept_videos: each unit (a video key's source file) a job on `engine`."""
    return lambda units: engine.imap(factory, _video_job, units, desc="videos")


def episode_frames(dataset, ep: int, keep: int, features: dict, video_keys=()) -> dict:
    """The first `keep` frames of episode `ep` as the writer takes them: {feature: [keep, ...]} (image features
    decoded to uint8 [keep, H, W, C]) and "task"."""
    from lerobot_fork.datasets.episode_reader import column_array

    keys = [k for k in features if k not in video_keys]  # video features are cut by video_cut, not from frames
    rows = dataset.episode_reader.table(ep, [*keys, "task_index"], stop=keep)

    frames = {}
    for key in keys:
        if features[key]["dtype"] == "image":
            frames[key] = np.stack([_decode_image(v) for v in rows.column(key).to_pylist()])
        else:
            frames[key] = column_array(rows.column(key))
    task_index = int(rows.column("task_index")[0].as_py())
    frames["task"] = dataset.meta.tasks.index[task_index]
    return frames


def _decode_image(value) -> np.ndarray:
    """A stored image feature (lerobot's {bytes, path} struct) as uint8 [H, W, C], as `datasets.Image` decodes it."""
    import PIL.Image

    data = value["bytes"] if value.get("bytes") is not None else Path(value["path"]).read_bytes()
    with PIL.Image.open(io.BytesIO(data)) as image:
        array = np.asarray(image)
    return array[..., None] if array.ndim == 2 else array
