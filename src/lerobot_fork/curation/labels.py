"""Outcome labels (success / failure per episode) of any LeRobotDataset, and the pair ids stored beside them.

Sources, in the order they are tried (the first one that exists labels the dataset; `success_from` names one):
    labels      a file given by the user (CSV, JSON records or parquet): `episode_index`, `success` (bool),
                optional `pair_id`
    next.success  lerobot-eval's frame-level flag: an episode succeeded when any of its frames says so
    next.reward   the episode's last reward > 0 (`reward>=X`: the last reward >= X)
    episodes:COL  an episode-level boolean column of meta/episodes (`success` is looked for by default)
    sidecar       `lerobot-fork convert`'s meta/lerobot_fork.json
Every other source that exists is compared with the one used: a disagreement is an error naming the episodes,
unless the source was chosen explicitly (a labels file, or `success_from`), which then wins and the
disagreements are reported.
"""

from __future__ import annotations

import json
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from lerobot_fork.datasets.episode_reader import episodes_column
from lerobot_fork.errors import ForkError

SUCCESS_FEATURE = "next.success"  # what lerobot-eval writes per frame
REWARD_FEATURE = "next.reward"
EPISODE_COLUMN = "success"  # episode-level column looked for in meta/episodes
AUTO_ORDER = ("next.success", "next.reward", "episodes", "sidecar")
HOW = ("pass --labels FILE (columns episode_index, success[, pair_id]; CSV, JSON or parquet), record a frame-level "
       "`next.success` feature (as lerobot-eval writes it) or `next.reward`, add an episode-level `success` column "
       "to meta/episodes, or convert with `lerobot-fork convert` (its sidecar holds the labels)")


@dataclass(frozen=True, eq=False)  # array fields: compare them with numpy
class Labels:
    success: np.ndarray  # [E] bool, episode e at e (columns: a dict costs 60 B an episode more)
    source: str  # the source used, e.g. "next.success", "labels file x.csv"
    pair_ids: np.ndarray | None = None  # [E] int64 stored pair ids, where the source stores them
    checked: tuple = ()  # other sources that exist and were compared
    overridden: dict = field(default_factory=dict)  # {source: [episodes]} that disagreed with an explicit choice

    def as_report(self) -> dict:
        successes = int(np.count_nonzero(self.success))
        return {"source": self.source, "checked": list(self.checked), "successes": successes,
                "failures": len(self.success) - successes,
                "overridden": {k: [int(e) for e in v] for k, v in self.overridden.items()}}


def episode_labels(dataset, *, labels_file=None, success_from: str | None = None, sidecar: dict | None = None,
                   flags: dict | None = None) -> Labels:
    """Labels for every episode of `dataset` (a LeRobotDataset) from the first source that exists (module doc).
    success_from: None (auto) | "labels" | "next.success" | "next.reward" | "reward>=X" | "episodes" |
    "episodes:COL" | "sidecar". flags: {feature: [E] float} the frame-level features of `flag_features`
    already summarized by a pass over the frames (curation.stream.scan; episode e at e); None: read here."""
    n = dataset.meta.total_episodes
    where = Path(dataset.root) / "meta" / "info.json"
    found: dict[str, tuple[dict, dict | None]] = {}  # name -> (success, pair ids)
    if labels_file is not None:
        found[f"labels file {Path(labels_file).name}"] = read_labels_file(labels_file, n)
    wanted = _parse_success_from(success_from)
    threshold = wanted[1] if wanted and wanted[0] == "next.reward" else None
    column = wanted[1] if wanted and wanted[0] == "episodes" else EPISODE_COLUMN
    frame_sources = {"next.success": SUCCESS_FEATURE, "next.reward": REWARD_FEATURE}
    for name in AUTO_ORDER:
        if name in frame_sources and frame_sources[name] in dataset.meta.features:
            key = frame_sources[name]
            found[_label(name, threshold)] = (_from_frames(dataset, key, threshold, (flags or {}).get(key)), None)
        elif name == "episodes" and column in _episode_columns(dataset):
            found[f"episodes:{column}"] = (_from_episodes(dataset, column), None)
        elif name == "sidecar" and sidecar is not None:
            eps = sidecar["episodes"]
            found["sidecar"] = ({r["episode_index"]: bool(r["success"]) for r in eps},
                                _pair_ids({r["episode_index"]: r["pair_id"] for r in eps}))
    if not found:
        raise ForkError(f"no outcome labels: {HOW}", file=where)
    if wanted is not None:
        name = _label(wanted[0], threshold) if wanted[0] != "episodes" else f"episodes:{column}"
        if wanted[0] == "labels":
            name = next((k for k in found if k.startswith("labels file")), None)
        if name not in found:
            raise ForkError(f"--success-from {success_from}: that source does not exist in this dataset "
                            f"(found: {', '.join(found) or 'none'})", file=where)
        explicit = True
    else:
        name, explicit = next(iter(found)), labels_file is not None
    success, pair_ids = found[name]
    overridden = {}
    for other, (values, _) in found.items():
        if other == name:
            continue
        differ = sorted(e for e in success if values.get(e) is not None and values[e] != success[e])
        if differ and not explicit:
            raise ForkError(f"outcome labels disagree: {name} and {other} differ on episodes {differ[:20]}"
                            f"{' ...' if len(differ) > 20 else ''} ({len(differ)} in all); pass --labels FILE or "
                            "--success-from SOURCE to choose", file=where, episode=differ[0])
        if differ:
            overridden[other] = differ
    return Labels(_column(success, n, bool, where, "success"), name,
                  None if pair_ids is None else _column(pair_ids, n, np.int64, where, "pair_id"),
                  tuple(k for k in found if k != name), overridden)


def _column(values: dict, n: int, dtype, where, key) -> np.ndarray:
    """[n] the values of episodes 0..n-1 of {episode: value}; a missing episode is an error naming it."""
    missing = sorted(set(range(n)) - set(values))
    if missing:
        raise ForkError(f"no {key} for episodes {missing[:10]} (the dataset has episodes 0..{n - 1})", file=where,
                        episode=missing[0], key=key)
    return np.fromiter((values[e] for e in range(n)), dtype, n)


def read_labels_file(path, n_episodes: int) -> tuple[dict, dict | None]:
    """({episode: success}, {episode: pair id} or None) from a CSV, JSON (records) or parquet file. Every episode
    of the dataset must be labelled exactly once."""
    path = Path(path)
    try:
        if path.suffix.lower() == ".csv":
            frame = pd.read_csv(path)
        elif path.suffix.lower() == ".parquet":
            frame = pd.read_parquet(path)
        elif path.suffix.lower() == ".json":
            frame = pd.DataFrame.from_records(json.loads(path.read_text()))
        else:
            raise ForkError("a labels file must be .csv, .json or .parquet", file=path)
    except ForkError:
        raise
    except Exception as err:  # noqa: BLE001 - unreadable file of any kind
        raise ForkError(f"cannot read the labels file ({type(err).__name__}: {err})", file=path) from None
    for key in ("episode_index", "success"):
        if key not in frame:
            raise ForkError("missing column", file=path, key=key)
    episodes = frame["episode_index"]
    if episodes.isna().any() or not all(float(e).is_integer() for e in episodes):
        raise ForkError("episode_index must be integers", file=path, key="episode_index")
    episodes = episodes.astype(np.int64).tolist()
    dup = sorted(e for e, n in Counter(episodes).items() if n > 1)  # (list.count per episode: quadratic)
    if dup:
        raise ForkError(f"episodes labelled more than once: {dup[:10]}", file=path, episode=dup[0], key="episode_index")
    missing = sorted(set(range(n_episodes)) - set(episodes))
    extra = sorted(set(episodes) - set(range(n_episodes)))
    if missing or extra:
        raise ForkError(f"the dataset has episodes 0..{n_episodes - 1}; missing {missing[:10]}, not in the dataset "
                        f"{extra[:10]}", file=path, episode=(missing or extra)[0], key="episode_index")
    success = {}
    for e, v in zip(episodes, frame["success"]):
        value = _as_bool(v)
        if value is None:
            raise ForkError(f"success must be true/false, found {v!r}", file=path, episode=e, key="success")
        success[e] = value
    pair_ids = None
    if "pair_id" in frame and frame["pair_id"].notna().any():
        pair_ids = _pair_ids(dict(zip(episodes, frame["pair_id"])), file=path)
    return success, pair_ids


def _pair_ids(values: dict, file=None) -> dict | None:
    """{episode: int pair id} when every episode has one, None when none has; a partial column is an error."""
    present = {e: v for e, v in values.items() if v is not None and not pd.isna(v)}
    if not present:
        return None
    if len(present) != len(values):
        missing = sorted(set(values) - set(present))
        raise ForkError(f"pair_id given for some episodes only (missing for {missing[:10]})", file=file,
                        episode=missing[0], key="pair_id")
    out = {}
    for e, v in present.items():
        if not float(v).is_integer():
            raise ForkError(f"pair_id must be an integer, found {v!r}", file=file, episode=e, key="pair_id")
        out[int(e)] = int(v)
    return out


def _as_bool(v) -> bool | None:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer, float, np.floating)) and not pd.isna(v) and v in (0, 1):
        return bool(v)
    if isinstance(v, str) and v.strip().lower() in ("true", "false", "1", "0"):
        return v.strip().lower() in ("true", "1")
    return None


def _parse_success_from(spec: str | None):
    if spec is None:
        return None
    if spec in ("labels", "next.success", "next.reward", "sidecar", "episodes"):
        return (spec, None)
    m = re.fullmatch(r"reward>=(.+)", spec)
    if m:
        try:
            return ("next.reward", float(m.group(1)))
        except ValueError:
            pass
    m = re.fullmatch(r"episodes:(.+)", spec)
    if m:
        return ("episodes", m.group(1))
    raise ForkError(f"--success-from {spec!r}: expected labels, next.success, next.reward, reward>=X, episodes, "
                    "episodes:COLUMN or sidecar", key="success_from")


def _label(name: str, threshold) -> str:
    if name == "next.reward":
        return f"next.reward (last reward >= {threshold:g})" if threshold is not None else "next.reward (last reward > 0)"
    return name


def flag_features(dataset) -> list[str]:
    """The frame-level outcome features `dataset` has (next.success, next.reward)."""
    return [key for key in (SUCCESS_FEATURE, REWARD_FEATURE) if key in dataset.meta.features]


def _from_frames(dataset, key: str, threshold, summary: np.ndarray | None = None) -> dict:
    """Per episode: any frame true (next.success) or the last reward's test (next.reward). summary: [E] float,
    episode e at e, already taken from the frames (1.0 where any next.success frame is true; the
    last next.reward)."""
    if summary is not None:
        summary = np.asarray(summary, np.float64)
        hit = summary != 0 if key == SUCCESS_FEATURE else summary >= threshold if threshold is not None else summary > 0
        return dict(enumerate(hit.tolist()))
    reader = getattr(dataset, "episode_reader", None)  # a SourceDataset: one episode's column at a time
    if reader is None:
        values = np.asarray(dataset.hf_dataset.select_columns([key]).with_format("numpy")[:][key], np.float64)
        values = values.reshape(len(values))  # [N]
        starts = episodes_column(dataset.meta.episodes, "dataset_from_index", np.int64)
        stops = episodes_column(dataset.meta.episodes, "dataset_to_index", np.int64)
        episodes = (values[a:b] for a, b in zip(starts, stops))
    else:
        episodes = (reader.columns(e, [key]).reshape(-1) for e in range(reader.total_episodes))
    out = {}
    for e, frames in enumerate(episodes):  # [T] float64
        if not np.isfinite(frames).all():
            raise ForkError("holds NaN or inf", file=Path(dataset.root) / "data", key=key)
        if key == SUCCESS_FEATURE:
            out[e] = bool((frames != 0).any())
        else:
            last = frames[-1]
            out[e] = bool(last >= threshold) if threshold is not None else bool(last > 0)
    return out


def _episode_columns(dataset) -> list[str]:
    episodes = dataset.meta.episodes
    return list(getattr(episodes, "column_names", None) or getattr(episodes, "columns", []))


def _from_episodes(dataset, column: str) -> dict:
    out = {}
    for e, v in enumerate(dataset.meta.episodes[column]):
        value = _as_bool(v)
        if value is None:
            raise ForkError(f"expected true/false, found {v!r}", file=Path(dataset.root) / "meta" / "episodes",
                            episode=e, key=column)
        out[e] = value
    return out
