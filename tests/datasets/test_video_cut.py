"""write_kept_videos on small LeRobotDatasets built with lerobot's own recording API."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import itertools

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import torch
from lerobot.configs import RGBEncoderConfig
from lerobot.datasets.compute_stats import aggregate_stats
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.video_utils import decode_video_frames, get_video_duration_in_s, get_video_info

from lerobot_fork.datasets.lerobot_writer import image_episode_stats
from lerobot_fork.datasets.video_cut import EpisodeVideos, cut_unit, write_kept_videos
from lerobot_fork.errors import ForkError

FPS = 10
CAM, WRIST = "observation.images.cam", "observation.images.wrist"
SHAPES = {CAM: (24, 32, 3), WRIST: (32, 32, 3)}  # libsvtav1 dies (SIGFPE) on 16x16 and 24x24
LENGTHS = [20, 30, 25, 40, 22]
# source files per key: episodes 0-2 in file 0, episodes 3-4 in file 1
NEW_FILE_AT = 3
# whole, prefix, (2 dropped), whole, copy of the prefix, whole; file 1 is referenced whole only
PLAN = [(0, 20), (1, 12), (3, 40), (1, 12), (4, 22)]
META_COLUMNS = ("chunk_index", "file_index", "from_timestamp", "to_timestamp")


def frame_image(ep: int, i: int, shape) -> np.ndarray:
    """[H, W, 3] uint8: background per episode, a white block that moves with the frame index."""
    h, w, _ = shape
    img = np.empty(shape, np.uint8)
    img[...] = (40 * ep + 10, 200 - 35 * ep, 5 * i)
    y, x = (i // (w - 6)) * 6 % (h - 6), i % (w - 6)
    img[y : y + 6, x : x + 6] = 255
    return img


def build_source(root: Path, rgb_encoder=None) -> LeRobotDataset:
    features = {
        "observation.state": {"dtype": "float32", "shape": (2,), "names": None},
        "action": {"dtype": "float32", "shape": (2,), "names": None},
        **{
            k: {"dtype": "video", "shape": s, "names": ["height", "width", "channels"]}
            for k, s in SHAPES.items()
        },
    }
    kwargs = {"rgb_encoder": rgb_encoder} if rgb_encoder is not None else {}
    ds = LeRobotDataset.create("local/src", fps=FPS, features=features, root=root, use_videos=True, **kwargs)
    for ep, length in enumerate(LENGTHS):
        # lerobot starts a new mp4 file once the current one would exceed this size
        ds.meta.info.video_files_size_in_mb = 1e-9 if ep == NEW_FILE_AT else 100
        for i in range(length):
            ds.add_frame(
                {
                    "observation.state": np.array([ep, i], np.float32),
                    "action": np.array([i, ep], np.float32),
                    **{k: frame_image(ep, i, s) for k, s in SHAPES.items()},
                    "task": "t",
                }
            )
        ds.save_episode()
    ds.finalize()
    return LeRobotDataset("local/src", root=root, video_backend="pyav")


@pytest.fixture(scope="module")
def av1_source(tmp_path_factory):
    """lerobot's default encoding (libsvtav1)."""
    return build_source(tmp_path_factory.mktemp("av1") / "src")


@pytest.fixture(scope="module")
def h264_source(tmp_path_factory):
    """H.264 with B-frames: the stream reorders frames."""
    encoder = RGBEncoderConfig(vcodec="h264", g=8, extra_options={"bf": 2})
    return build_source(tmp_path_factory.mktemp("h264") / "src", rgb_encoder=encoder)


@pytest.fixture(scope="module")
def av1_cut(av1_source, tmp_path_factory):
    out = tmp_path_factory.mktemp("av1_cut")
    return out, write_kept_videos(av1_source, PLAN, out, progress=False)


def video_file(root: Path, key: str, meta: dict) -> Path:
    return (
        root
        / f"videos/{key}/chunk-{meta[f'videos/{key}/chunk_index']:03d}/file-{meta[f'videos/{key}/file_index']:03d}.mp4"
    )


def decode_segment(root: Path, key: str, meta: dict, n: int) -> torch.Tensor:
    """[n, C, H, W] uint8 frames of the segment that meta locates."""
    start = meta[f"videos/{key}/from_timestamp"]
    return decode_video_frames(
        video_file(root, key, meta),
        [start + i / FPS for i in range(n)],
        1e-4,
        backend="pyav",
        return_uint8=True,
    )


def source_frames(ds: LeRobotDataset, key: str, ep: int, n: int) -> torch.Tensor:
    return decode_segment(ds.root, key, ds.meta.episodes[ep], n)


def all_frames(path: Path) -> list[np.ndarray]:
    with av.open(str(path)) as c:
        return [f.to_ndarray(format="rgb24") for f in c.decode(c.streams.video[0])]


def packets(path: Path) -> list[av.Packet]:
    with av.open(str(path)) as c:
        return [p for p in c.demux(c.streams.video[0]) if p.pts is not None]


def test_lerobot_episode_packets_are_self_contained_and_in_order(av1_source):
    """The assumption behind the packet copy: each episode starts at a key frame, decodes from its own packets
    alone, and (default libsvtav1) never reorders frames."""
    for key in SHAPES:
        for ep in range(len(LENGTHS)):
            meta = av1_source.meta.episodes[ep]
            path = video_file(av1_source.root, key, meta)
            start = round(meta[f"videos/{key}/from_timestamp"] * FPS)
            with av.open(str(path)) as c:
                s = c.streams.video[0]
                own = [
                    p
                    for p in c.demux(s)
                    if p.pts is not None and start <= round(p.pts * s.time_base * FPS) < start + LENGTHS[ep]
                ]
                assert len(own) == LENGTHS[ep]
                assert own[0].is_keyframe
                assert all(b.pts > a.pts and a.dts == a.pts for a, b in itertools.pairwise(own))
                decoder = av.CodecContext.create(s.codec_context.name, "r")
                decoder.extradata = s.codec_context.extradata
                alone = [f.to_ndarray(format="rgb24") for p in [*own, None] for f in decoder.decode(p)]
            in_file = all_frames(path)[start : start + LENGTHS[ep]]
            assert len(alone) == LENGTHS[ep]
            assert all(np.array_equal(a, b) for a, b in zip(alone, in_file))


def test_cut_frames_are_the_source_prefixes(av1_source, av1_cut):
    out, result = av1_cut
    assert len(result) == len(PLAN) and all(isinstance(r, EpisodeVideos) for r in result)
    for key in SHAPES:
        for (ep, keep_len), r in zip(PLAN, result):
            assert torch.equal(
                decode_segment(out, key, r.meta, keep_len), source_frames(av1_source, key, ep, keep_len)
            )
        # file 0 holds episodes 0 and the 12-frame prefix of 1, once; file 1 holds 3 and 4
        files = sorted((out / f"videos/{key}").rglob("*.mp4"))
        assert [f.relative_to(out).as_posix() for f in files] == [
            f"videos/{key}/chunk-000/file-000.mp4",
            f"videos/{key}/chunk-000/file-001.mp4",
        ]
        assert [len(packets(f)) for f in files] == [20 + 12, 40 + 22]
        assert [len(all_frames(f)) for f in files] == [20 + 12, 40 + 22]
        dropped = source_frames(av1_source, key, 2, LENGTHS[2]).permute(0, 2, 3, 1).numpy().astype(int)
        for frame in (f for path in files for f in all_frames(path)):
            assert np.abs(dropped - frame).mean(axis=(1, 2, 3)).min() > 20
        assert list(out.iterdir()) == [out / "videos"]  # no temporary files left


def test_meta_lays_segments_end_to_end(av1_source, av1_cut):
    out, result = av1_cut
    assert result[1].meta == result[3].meta  # copies share one segment
    for key in SHAPES:
        by_file: dict[Path, list] = {}
        for (ep, keep_len), r in zip(PLAN, result):
            assert set(r.meta) == {f"videos/{k}/{n}" for k in SHAPES for n in META_COLUMNS}
            assert all(
                type(r.meta[f"videos/{key}/{n}"]) is t for n, t in zip(META_COLUMNS, (int, int, float, float))
            )
            span = (r.meta[f"videos/{key}/from_timestamp"], r.meta[f"videos/{key}/to_timestamp"])
            assert span[1] == pytest.approx(span[0] + keep_len / FPS)
            by_file.setdefault(video_file(out, key, r.meta), set()).add(span)
        for path, spans in by_file.items():
            spans = sorted(spans)
            assert spans[0][0] == 0 and all(a[1] == pytest.approx(b[0]) for a, b in itertools.pairwise(spans))
            assert spans[-1][1] == pytest.approx(get_video_duration_in_s(path))
        # file 1 is referenced whole and by nothing else: copied as is, source timestamps kept
        src_meta = av1_source.meta.episodes[3]
        assert (out / f"videos/{key}/chunk-000/file-001.mp4").read_bytes() == video_file(
            av1_source.root, key, src_meta
        ).read_bytes()
        for ts in ("from_timestamp", "to_timestamp"):
            assert result[2].meta[f"videos/{key}/{ts}"] == src_meta[f"videos/{key}/{ts}"]
        # file 0 is cut: episode 0 first, then the prefix of 1
        assert result[0].meta[f"videos/{key}/from_timestamp"] == 0.0
        assert result[1].meta[f"videos/{key}/from_timestamp"] == pytest.approx(2.0)


def test_curated_dataset_loads_with_lerobot(av1_source, av1_cut, tmp_path):
    """Metadata written by hand from the result (as the caller does) loads and serves the kept frames."""
    out, result = av1_cut
    root = tmp_path / "cut"
    shutil.copytree(out / "videos", root / "videos")
    src = av1_source.root
    data = pq.read_table(src / "data/chunk-000/file-000.parquet")
    episodes = pq.read_table(src / "meta/episodes/chunk-000/file-000.parquet")
    src_ep = np.asarray(data["episode_index"])
    rows, ep_rows, index = [], [], 0
    for new, ((ep, keep_len), r) in enumerate(zip(PLAN, result)):
        part = data.take(np.flatnonzero(src_ep == ep)[:keep_len])
        part = part.set_column(
            part.schema.get_field_index("episode_index"), "episode_index", pa.array([new] * keep_len)
        )
        rows.append(
            part.set_column(
                part.schema.get_field_index("index"), "index", pa.array(range(index, index + keep_len))
            )
        )
        row = {k: v[0] for k, v in episodes.take([ep]).to_pydict().items() if not k.startswith("stats/")}
        row |= {
            "episode_index": new,
            "length": keep_len,
            "dataset_from_index": index,
            "dataset_to_index": index + keep_len,
        }
        ep_rows.append(row | r.meta)
        index += keep_len
    for rel, table in (("data", pa.concat_tables(rows)), ("meta/episodes", pa.Table.from_pylist(ep_rows))):
        (root / rel / "chunk-000").mkdir(parents=True)
        pq.write_table(table, root / rel / "chunk-000/file-000.parquet")
    for name in ("tasks.parquet", "stats.json"):
        shutil.copy(src / "meta" / name, root / "meta" / name)
    info = json.loads((src / "meta/info.json").read_text())
    info |= {"total_episodes": len(PLAN), "total_frames": index, "splits": {"train": f"0:{len(PLAN)}"}}
    (root / "meta/info.json").write_text(json.dumps(info))

    ds = LeRobotDataset("local/cut", root=root, video_backend="pyav")
    assert len(ds) == index == sum(k for _, k in PLAN)
    for new, (ep, keep_len) in enumerate(PLAN):
        first = ds.meta.episodes[new]["dataset_from_index"]
        for i in (0, keep_len - 1):
            item = ds[first + i]
            assert item["episode_index"] == new and item["observation.state"].tolist() == [ep, i]
            for key in SHAPES:
                expected = source_frames(av1_source, key, ep, keep_len)[i]
                assert torch.equal((item[key] * 255).round().to(torch.uint8), expected)


def test_stats(av1_source, av1_cut):
    _, result = av1_cut
    src_episodes = pq.read_table(av1_source.root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    for key in SHAPES:
        for (ep, keep_len), r in zip(PLAN, result):
            got = r.stats[key]
            if keep_len == LENGTHS[ep]:
                expected = {s: np.asarray(src_episodes[ep][f"stats/{key}/{s}"]) for s in got}
            else:
                frames = (
                    source_frames(av1_source, key, ep, keep_len).permute(0, 2, 3, 1).numpy()
                )  # [T, H, W, C]
                expected = image_episode_stats(frames, av1_source.meta.features[key])
            assert set(got) == set(expected) >= {"min", "max", "mean", "std", "count", "q01", "q99"}
            for s in expected:
                np.testing.assert_allclose(got[s], expected[s], rtol=1e-6, atol=1e-9)
            assert got["count"].tolist() == [keep_len]
        # the prefix's stats differ from its whole episode's, and aggregate with the source's stats
        assert not np.allclose(result[1].stats[key]["mean"], np.asarray(src_episodes[1][f"stats/{key}/mean"]))
        source_stats = {
            key: {s: np.asarray(src_episodes[1][f"stats/{key}/{s}"]) for s in result[1].stats[key]}
        }
        total = aggregate_stats([{key: r.stats[key]} for r in result] + [source_stats])
        assert total[key]["count"].tolist() == [sum(k for _, k in PLAN) + LENGTHS[1]]
        assert total[key]["mean"].shape == (3, 1, 1)


def test_plan_order_other_than_source_order(av1_source, tmp_path):
    plan = [(4, 9), (2, 25), (0, 1), (3, 40)]  # file 1: 3 whole then the prefix of 4; file 0: 0 and 2
    result = write_kept_videos(av1_source, plan, tmp_path, progress=False)
    for key in SHAPES:
        for (ep, keep_len), r in zip(plan, result):
            got = decode_segment(tmp_path, key, r.meta, keep_len)
            assert torch.equal(got, source_frames(av1_source, key, ep, keep_len))
        assert [result[i].meta[f"videos/{key}/from_timestamp"] for i in range(4)] == [4.0, 0.1, 0.0, 0.0]
        assert [result[i].meta[f"videos/{key}/file_index"] for i in range(4)] == [1, 0, 0, 1]


def test_deterministic(av1_source, av1_cut, tmp_path):
    out, result = av1_cut
    again = write_kept_videos(av1_source, PLAN, tmp_path, progress=False)
    assert [r.meta for r in again] == [r.meta for r in result]
    files = sorted(p.relative_to(out) for p in out.rglob("*.mp4"))
    assert files == sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*.mp4"))
    assert all((out / f).read_bytes() == (tmp_path / f).read_bytes() for f in files)


def test_units_run_out_of_order_and_twice_give_the_same_files(av1_source, av1_cut, tmp_path):
    """What a pool of workers does: each unit (key, source file) on its own, in any order, a retried one run
    again over its earlier output; a killed run's temporary files are gone at the end."""
    out, result = av1_cut
    (tmp_path / ".video_cut" / "killed-run").mkdir(parents=True)
    seen = []

    def run(units):
        assert len(units) == 2 * len(SHAPES)  # per key: file 0 cut, file 1 copied
        assert [u.copy for u in units] == [False, True] * len(SHAPES)
        done = {}
        for k in reversed(range(len(units))):
            cut_unit(av1_source.meta, units[k])  # a first attempt, replaced whole by the retry
            done[k] = cut_unit(av1_source.meta, units[k])
            seen.append(units[k].key)
        return [done[k] for k in range(len(units))]

    again = write_kept_videos(av1_source, PLAN, tmp_path, progress=False, run=run)
    assert seen
    assert [r.meta for r in again] == [r.meta for r in result]
    for a, b in zip(again, result):
        assert a.stats.keys() == b.stats.keys()
        for key in a.stats:
            for stat in a.stats[key]:
                np.testing.assert_array_equal(a.stats[key][stat], b.stats[key][stat])
    files = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    assert all((out / f).read_bytes() == (tmp_path / f).read_bytes() for f in files)
    assert not (tmp_path / ".video_cut").exists()


def test_reordering_stream_prefix_is_reencoded(h264_source, tmp_path):
    ds = h264_source
    path = video_file(ds.root, CAM, ds.meta.episodes[0])
    assert any(b.pts < a.pts for a, b in zip(packets(path), packets(path)[1:]))  # B-frames: reordered
    plan = [(0, 20), (1, 12), (2, 9)]  # whole, two prefixes; 3 and 4 dropped
    result = write_kept_videos(ds, plan, tmp_path, progress=False)
    for key in SHAPES:
        out_file = tmp_path / f"videos/{key}/chunk-000/file-000.mp4"
        assert len(packets(out_file)) == len(all_frames(out_file)) == 20 + 12 + 9
        assert get_video_info(out_file)["video.codec"] == "h264"
        assert not (tmp_path / f"videos/{key}/chunk-000/file-001.mp4").exists()
        for (ep, keep_len), r in zip(plan, result):
            got, expected = (
                decode_segment(tmp_path, key, r.meta, keep_len),
                source_frames(ds, key, ep, keep_len),
            )
            if keep_len == LENGTHS[ep]:
                assert torch.equal(got, expected)  # whole: packets copied even though they reorder
            else:
                assert not torch.equal(got, expected)  # re-encoded: lossy, but close
                assert (got.float() - expected.float()).abs().mean() < 6
                frames = expected.permute(0, 2, 3, 1).numpy()
                np.testing.assert_allclose(
                    r.stats[key]["mean"],
                    image_episode_stats(frames, ds.meta.features[key])["mean"],
                    rtol=1e-6,
                )


@pytest.mark.parametrize(
    ("plan", "words"),
    [
        ([(0, 0)], ["episode 0", "keep_len", "not in 1..20"]),
        ([(1, 31)], ["episode 1", "keep_len", "not in 1..30"]),
        ([(5, 3)], ["episode 5", "key episode_index", "out of range"]),
        ([(-1, 3)], ["episode -1", "key episode_index", "out of range"]),
        ([(1, 5), (0, 20), (1, 6)], ["episode 1", "key keep_len", "keep_len 5 and 6"]),
        ([(1, 2.5)], ["plan entry 0", "pair of ints"]),
        ([], ["names no episode"]),
    ],
)
def test_bad_plan(av1_source, tmp_path, plan, words):
    with pytest.raises(ForkError) as info:
        write_kept_videos(av1_source, plan, tmp_path, progress=False)
    assert all(w in str(info.value) for w in words), str(info.value)
    assert not list(tmp_path.rglob("*.mp4"))


def test_no_video_keys(tmp_path):
    features = {"observation.state": {"dtype": "float32", "shape": (2,), "names": None}}
    ds = LeRobotDataset.create(
        "local/novideo", fps=FPS, features=features, root=tmp_path / "src", use_videos=False
    )
    for i in range(3):
        ds.add_frame({"observation.state": np.zeros(2, np.float32), "task": "t"})
    ds.save_episode()
    ds.finalize()
    ds = LeRobotDataset("local/novideo", root=tmp_path / "src", video_backend="pyav")
    with pytest.raises(ForkError, match="no video feature"):
        write_kept_videos(ds, [(0, 3)], tmp_path / "out", progress=False)
