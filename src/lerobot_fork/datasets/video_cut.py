"""Cut the video features of a LeRobotDataset v3 to a curation plan (prefixes, dropped and repeated episodes).

Routes, per video key and source mp4 holding a referenced episode:
* copy: the file holds only referenced episodes, all kept whole -> `shutil.copy`, source timestamps kept.
* remux: otherwise each referenced episode becomes one segment of stream-copied packets (decodes
  bit-identically): all its packets when kept whole; for a prefix the first keep_len packets in decode order,
  exact only when the episode reorders no frame (pts strictly increasing in decode order), as with lerobot's
  default libsvtav1 encoding (checked in the tests).
* re-encode: a prefix of an episode that reorders frames (e.g. H.264 with B-frames) is decoded and encoded
  again with the source's settings (`encoder_config_from_video_info`) by lerobot's `encode_video_frames`.
  Whole episodes are never re-encoded.
Segments are joined by lerobot's `concatenate_video_files` (stream copy), end to end from t=0 in source order:
from_timestamp = frames before / fps, to = from + keep_len / fps. Layout: one output file per source file with
a referenced episode, same chunk/file index (as `delete_episodes`), so indices may have gaps; a repeated
episode is written once and its copies share the segment. Stats: a whole episode keeps its source stats, a
prefix gets `image_episode_stats` of the source's decoded prefix frames. Each (video key, source file) is one
`VideoUnit`, cut on its own by `cut_unit`, so the units can run in parallel (`write_kept_videos(run=)`).
"""

from __future__ import annotations

import itertools
import operator
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import av
import numpy as np
from lerobot.configs import encoder_config_from_video_info
from lerobot.datasets.compute_stats import sample_indices
from lerobot.datasets.image_writer import write_image
from lerobot.datasets.io_utils import load_episodes, load_nested_dataset
from lerobot.datasets.utils import EPISODES_DIR
from lerobot.datasets.video_utils import concatenate_video_files, encode_video_frames
from tqdm import tqdm

from lerobot_fork.datasets.lerobot_writer import image_episode_stats
from lerobot_fork.errors import ForkError


@dataclass(frozen=True)
class EpisodeVideos:
    meta: dict  # {"videos/<key>/chunk_index", ".../file_index", ".../from_timestamp", ".../to_timestamp"} per key
    stats: dict  # {<key>: {stat: np.ndarray}}: lerobot's per-episode stats over the kept frames


def write_kept_videos(dataset, plan, staging_root, *, progress=True, run=None) -> list[EpisodeVideos]:
    """Write the mp4 files of every video key of `dataset` cut to `plan` under `staging_root`.

    plan: (source_episode_index, keep_len) per output episode, in output order. Files follow
    `dataset.meta.video_path`. Returns one EpisodeVideos per output episode, in plan order.
    run: `run(units) -> results in unit order`, where each result is `cut_unit(meta, unit)` run anywhere that
    reads the source and writes the staging folder at the same paths (curate's Ray engine: one unit per worker
    job); None: here, one after another. A unit is one (video key, source file): its output file is written
    whole or not at all, so a unit that runs again replaces it.
    """
    meta = dataset.meta
    if not meta.video_keys:
        raise ForkError("dataset has no video feature (dtype 'video')", file=meta.root)
    episodes = meta.episodes if meta.episodes is not None else load_episodes(meta.root)
    keep = _checked_plan(meta.total_episodes, episodes, plan)  # {source episode: keep_len}
    length = {ep: int(episodes[ep]["length"]) for ep in keep}
    staging_root = Path(staging_root)
    staging_root.mkdir(parents=True, exist_ok=True)
    units = video_units(meta, episodes, keep, length, staging_root)
    shutil.rmtree(staging_root / _TMP, ignore_errors=True)  # a killed earlier run's leftovers
    whole_stats = _source_stats(meta, [ep for ep in keep if keep[ep] == length[ep]])
    metas, stats = {ep: {} for ep in keep}, {ep: {} for ep in keep}
    results = (cut_unit(meta, unit) for unit in units) if run is None else run(units)
    with tqdm(total=len(meta.video_keys) * len(keep), desc="cut videos", disable=not progress) as bar:
        for unit, result in zip(units, results):
            for ep, (span, prefix_stats) in result.items():
                metas[ep] |= dict(zip([f"videos/{unit.key}/{n}" for n in _META], (unit.chunk, unit.file, *span)))
                stats[ep][unit.key] = whole_stats[ep][unit.key] if prefix_stats is None else prefix_stats
            bar.update(len(unit.cuts))
    shutil.rmtree(staging_root / _TMP, ignore_errors=True)  # units killed midway leave their temporary files here
    return [
        EpisodeVideos(meta=dict(metas[ep]), stats={k: dict(v) for k, v in stats[ep].items()})
        for ep, _ in plan
    ]


@dataclass(frozen=True)
class VideoUnit:
    """One output mp4: a video key's source file cut to the plan (small and picklable)."""

    key: str
    chunk: int
    file: int
    src: str
    dst: str
    tmp: str  # a folder for the unit's temporary files, on dst's file system
    cuts: tuple  # ((episode, start frame in the file, length, keep_len), ...) in source order
    copy: bool  # the file holds only referenced episodes, all kept whole: copied as it is
    spans: tuple  # with copy: the source's (from, to) timestamps of each cut's episode


def video_units(meta, episodes, keep: dict, length: dict, staging_root: Path) -> list[VideoUnit]:
    """The units of `keep` {source episode: keep_len}, per video key and source file in (chunk, file) order."""
    units = []
    for key in meta.video_keys:
        col = {n: np.asarray(episodes[f"videos/{key}/{n}"]) for n in ("chunk_index", "file_index")}  # [E]
        span = np.stack([episodes[f"videos/{key}/{n}_timestamp"] for n in ("from", "to")], 1)  # [E, 2]
        start = np.round(span[:, 0] * meta.fps).astype(int)  # [E] first frame of each episode in its file
        by_file: dict[tuple[int, int], list[int]] = {}
        for ep in sorted(keep, key=lambda e: start[e]):  # source order within each file
            by_file.setdefault((int(col["chunk_index"][ep]), int(col["file_index"][ep])), []).append(ep)
        for (chunk, file), eps in sorted(by_file.items()):
            src, dst = (
                str(root / meta.video_path.format(video_key=key, chunk_index=chunk, file_index=file))
                for root in (Path(meta.root), staging_root)
            )
            in_file = np.flatnonzero((col["chunk_index"] == chunk) & (col["file_index"] == file))
            copy = set(in_file.tolist()) == set(eps) and all(keep[ep] == length[ep] for ep in eps)
            units.append(VideoUnit(key, chunk, file, src, dst, str(staging_root / _TMP),
                                   tuple((ep, int(start[ep]), length[ep], keep[ep]) for ep in eps), copy,
                                   tuple(tuple(float(t) for t in span[ep]) for ep in eps)))
    return units


def cut_unit(meta, unit: VideoUnit) -> dict[int, tuple[tuple[float, float], dict | None]]:
    """Write `unit.dst`; {episode: ((from, to) timestamps in it, stats of its decoded prefix or None when it
    is kept whole)}. The file is made in a temporary folder under `unit.tmp` and moved in when complete."""
    dst = Path(unit.dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    Path(unit.tmp).mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=unit.tmp, prefix=f"{unit.key}-{unit.chunk}-{unit.file}-") as tmp:
        partial = Path(tmp) / dst.name
        if unit.copy:
            shutil.copy(unit.src, partial)
            out = {ep: (span, None) for (ep, *_), span in zip(unit.cuts, unit.spans)}
        else:
            out = _cut_file(Path(unit.src), partial, unit.cuts, meta, unit.key, Path(tmp))
        os.replace(partial, dst)
    return out


_TMP = ".video_cut"  # under the staging folder: the units' temporary files
_META = ("chunk_index", "file_index", "from_timestamp", "to_timestamp")  # per-key episode columns


def _checked_plan(total: int, episodes, plan) -> dict[int, int]:
    """{source episode: keep_len}, or ForkError for an entry out of range or copies that disagree."""
    keep: dict[int, int] = {}
    for n, entry in enumerate(plan):
        try:
            ep, keep_len = (operator.index(value) for value in entry)
        except (TypeError, ValueError) as e:
            raise ForkError(f"plan entry {n} is not a (source_episode_index, keep_len) pair of ints") from e
        if not 0 <= ep < total:
            raise ForkError(f"plan entry {n}: out of range 0..{total - 1}", episode=ep, key="episode_index")
        length = int(episodes[ep]["length"])
        if not 1 <= keep_len <= length:
            raise ForkError(
                f"plan entry {n}: keep_len {keep_len} not in 1..{length}", episode=ep, key="keep_len"
            )
        if keep.setdefault(ep, keep_len) != keep_len:
            raise ForkError(f"copies ask for keep_len {keep[ep]} and {keep_len}", episode=ep, key="keep_len")
    if not keep:
        raise ForkError("the plan names no episode")
    return keep


def _source_stats(meta, episodes: list[int]) -> dict[int, dict[str, dict[str, np.ndarray]]]:
    """Source per-episode stats of the video keys: {episode: {key: {stat: array}}}."""
    if not episodes:
        return {}
    # meta.episodes drops the stats/ columns, so read them from the episodes parquet with lerobot's loader.
    table = load_nested_dataset(meta.root / EPISODES_DIR, episodes=episodes)
    columns = [
        c for c in table.column_names if c[:6] == "stats/" and c[6:].rsplit("/", 1)[0] in meta.video_keys
    ]
    out: dict[int, dict] = {}
    for row in table.select_columns(["episode_index", *columns]):
        ep_stats = out.setdefault(int(row["episode_index"]), {})
        for c in columns:
            key, stat = c[6:].rsplit("/", 1)
            ep_stats.setdefault(key, {})[stat] = np.asarray(row[c])  # [C, 1, 1], count [1]
    for ep in episodes:
        for key in meta.video_keys:
            if key not in out.get(ep, {}):
                raise ForkError("source episodes metadata has no stats for this video", episode=ep, key=key)
    return out


def _cut_file(src, dst, cuts, meta, key, tmp) -> dict[int, tuple[tuple[float, float], dict | None]]:
    """Write dst from one segment per cut (episode, start frame, length, keep_len); {episode: ((from, to),
    prefix stats or None)}."""
    segments, out, frames_before, fps, feature = [], {}, 0, meta.fps, meta.features[key]
    with av.open(str(src)) as container:
        stream = container.streams.video[0]
        packets_of = _episode_packets(container, stream, cuts, fps)
        for (ep, start, length, keep_len), packets in zip(cuts, packets_of):
            where = {"episode": ep, "key": key, "file": src}
            if len(packets) != length:
                raise ForkError(f"{len(packets)} video packets for an episode of {length} frames", **where)
            if not packets[0].is_keyframe:
                raise ForkError("episode video does not start at a key frame, cannot copy it", **where)
            segment = tmp / f"{key}-{ep}.mp4"
            reordered = any(b.pts <= a.pts for a, b in itertools.pairwise(packets))
            prefix_stats = None
            if keep_len < length:
                if (feature.get("info") or {}).get("is_depth_map"):
                    raise ForkError("cutting a depth-map video to a prefix is not supported", **where)
                prefix_stats = _prefix(src, segment if reordered else None, start, keep_len, fps, feature, where)
            if keep_len < length and reordered:
                _check_reencoded(segment, stream, keep_len, where)
            else:
                _remux(packets[:keep_len], stream, segment)
            segments.append(segment)
            out[ep] = ((frames_before / fps, frames_before / fps + keep_len / fps), prefix_stats)
            frames_before += keep_len
    concatenate_video_files(segments, dst)
    return out


def _episode_packets(container, stream, cuts, fps):
    """Yield each cut's packets in decode order (one demux pass; episodes are contiguous in decode order)."""
    ends = [(start, start + length) for _, start, length, _ in cuts]
    i, packets = 0, []
    for packet in container.demux(stream):
        if packet.pts is None:  # demux flush packet
            continue
        frame = round(float(packet.pts * stream.time_base) * fps)
        while i < len(ends) and frame >= ends[i][1]:
            yield packets
            i, packets = i + 1, []
        if i == len(ends):
            return
        if frame >= ends[i][0]:
            packets.append(packet)
    for _ in range(i, len(ends)):
        yield packets
        packets = []


def _remux(packets, template, path: Path) -> None:
    # lerobot stream-copies only whole files (concatenate_video_files); this copies a range of packets.
    offset = min(p.pts for p in packets)
    with av.open(str(path), "w") as out:
        stream = out.add_stream_from_template(template=template, opaque=True)
        stream.time_base = template.time_base
        for packet in packets:
            packet.pts, packet.dts = packet.pts - offset, packet.dts - offset
            packet.stream = stream
            out.mux(packet)


def _prefix(src, reencode_to, start, keep_len, fps, feature, where) -> dict[str, np.ndarray]:
    """Stats of the decoded prefix frames; when `reencode_to` is set, also encode them there like lerobot."""
    wanted, sampled, count = set(sample_indices(keep_len)), {}, 0
    frames_dir = reencode_to.with_suffix("") if reencode_to is not None else None
    if frames_dir is not None:
        frames_dir.mkdir()
    for i, image in _decode_prefix(src, start, keep_len, fps):  # [H, W, C] uint8
        if i in wanted:
            sampled[i] = image
        if frames_dir is not None:
            write_image(image, frames_dir / f"frame-{i:06d}.png")
        count += 1
    if count != keep_len:
        raise ForkError(f"decoded {count} of the {keep_len} kept frames", **where)
    if frames_dir is not None:
        encoder = encoder_config_from_video_info(feature.get("info"))
        encode_video_frames(frames_dir, reencode_to, fps, encoder, overwrite=True)
        shutil.rmtree(frames_dir)
    return image_episode_stats(_Sampled(keep_len, sampled), feature)


def _decode_prefix(path, start: int, keep_len: int, fps: int):
    """Yield (i, [H, W, C] uint8) for frames start+i, i < keep_len, of the file, in presentation order."""
    # lerobot's decode_video_frames holds every frame of the range in memory; this streams them.
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        container.seek(round(start / fps / stream.time_base), backward=True, any_frame=False, stream=stream)
        for frame in container.decode(stream):
            i = round(float(frame.pts * stream.time_base) * fps) - start
            if i >= keep_len:
                return
            if i >= 0:
                yield i, frame.to_ndarray(format="rgb24")


class _Sampled:
    """[T, H, W, C] stand-in holding only the frames lerobot's stats sampling reads (KeyError on any other)."""

    def __init__(self, length: int, frames: dict[int, np.ndarray]):
        self.length, self.frames = length, frames

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, i: int) -> np.ndarray:
        return self.frames[i]


def _check_reencoded(segment: Path, source_stream, keep_len: int, where: dict) -> None:
    with av.open(str(segment)) as container:
        stream = container.streams.video[0]
        frames = sum(1 for p in container.demux(stream) if p.pts is not None)
        same_params = stream.codec_context.extradata == source_stream.codec_context.extradata
    if frames != keep_len:
        raise ForkError(f"re-encoded prefix has {frames} frames instead of {keep_len}", **where)
    if not same_params:  # concatenation keeps the first segment's codec parameters for the whole file
        raise ForkError("re-encoded prefix has codec parameters other than the source file's", **where)
