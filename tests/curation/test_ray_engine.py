"""`curate --engine ray` on a local Ray cluster started here: the same truncation table, metadata and frames as
the local engine, an output lerobot loads, and a worker killed mid-run retried without a trace."""

import json

import numpy as np
import pandas as pd
import pytest

ray = pytest.importorskip("ray", reason="the ray extra is not installed (pip install 'lerobot-fork[ray]')")

from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_fork.curation import stream
from lerobot_fork.curation.curate import CurateConfig, curate
from lerobot_fork.datasets.synthetic_pairs import write_synthetic_pairs


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    root = tmp_path_factory.mktemp("syn") / "syn"
    out = write_synthetic_pairs(root, "local/syn", pairs=12, seed=11, dim=6, adim=3, lengths=(40, 60), progress=False)
    return root, out["labels"]


def _frames(root, repo):
    ds = LeRobotDataset(repo, root=root, video_backend="pyav")
    return ds, ds.hf_dataset.with_format("numpy")[:]


def _curation_record(root):
    return json.loads((root / "meta" / "lerobot_fork_curation.json").read_text())


@pytest.mark.parametrize("preset", ["auto", "paper"])
def test_ray_equals_local(cluster, synthetic, tmp_path, monkeypatch, preset):
    root, labels = synthetic
    monkeypatch.setattr(stream, "MINE_BATCH", 4)  # several mining jobs
    monkeypatch.setattr(stream, "SCAN_PART", 7)
    monkeypatch.setattr(stream, "WRITE_PART", 5)  # several data files
    config = CurateConfig(preset=preset, labels=str(labels))
    local = curate("local/syn", root, "local/a", tmp_path / "a", config, progress=False)
    far = curate("local/syn", root, "local/b", tmp_path / "b", config, progress=False, engine="ray")
    pd.testing.assert_frame_equal(local.table, far.table)
    for path in ("meta/lerobot_fork_truncation.parquet", "meta/stats.json", "meta/tasks.parquet",
                 "report/summary.json"):
        assert (tmp_path / "a" / path).read_bytes() == (tmp_path / "b" / path).read_bytes(), path
    assert _curation_record(tmp_path / "a") == _curation_record(tmp_path / "b")
    ds_a, a = _frames(tmp_path / "a", "local/a")
    ds_b, b = _frames(tmp_path / "b", "local/b")
    assert ds_b.meta.total_episodes == ds_a.meta.total_episodes and len(a["index"]) == len(b["index"])
    for key in a:
        np.testing.assert_array_equal(np.asarray(a[key]), np.asarray(b[key]), err_msg=key)
    parts = len(list((tmp_path / "b" / "data").glob("*/*.parquet")))
    assert parts > 1 and len(list((tmp_path / "b" / "meta/episodes").glob("*/*.parquet"))) == parts
    _assert_same_episode_rows(ds_a, ds_b)


def _assert_same_episode_rows(ds_a, ds_b):
    """meta/episodes: the same columns in the same order and the same values, but for where the rows and the
    frames are stored (the Ray engine writes a data file and a meta/episodes file per part)."""
    def rows(ds):
        table = ds.meta.episodes.data.table
        return table.drop([c for c in table.column_names if c.startswith(("data/", "meta/episodes/"))])

    assert ds_a.meta.episodes.column_names == ds_b.meta.episodes.column_names
    assert rows(ds_a).schema == rows(ds_b).schema
    assert rows(ds_a).to_pylist() == rows(ds_b).to_pylist()


def _staged_data(parent, name):
    return list(parent.glob(f".{name}.partial-*/{name}/data/*/*.parquet"))


def test_a_worker_killed_mid_run_is_retried_and_the_output_is_identical(cluster, synthetic, tmp_path, monkeypatch):
    import threading
    import time

    import psutil

    root, labels = synthetic
    for name, value in (("MINE_BATCH", 2), ("SCAN_PART", 3), ("WRITE_PART", 1)):  # many small jobs
        monkeypatch.setattr(stream, name, value)
    config = CurateConfig(labels=str(labels))
    local = curate("local/syn", root, "local/a", tmp_path / "a", config, progress=False)
    killed, done = [], threading.Event()

    def kill_one_writer():  # once the write stage has a file in the staging folder, kill a Ray worker
        while not done.is_set() and not killed:
            if _staged_data(tmp_path, "b"):
                for proc in psutil.process_iter(["cmdline"]):
                    if "CurateWorker" in " ".join(proc.info["cmdline"] or []):
                        proc.kill()
                        killed.append(proc.pid)
                        break
            time.sleep(0.05)

    thread = threading.Thread(target=kill_one_writer, daemon=True)
    thread.start()
    try:
        far = curate("local/syn", root, "local/b", tmp_path / "b", config, progress=False, engine="ray")
    finally:
        done.set()
        thread.join()
    assert killed, "no Ray worker was running during the write stage"
    pd.testing.assert_frame_equal(local.table, far.table)
    _, a = _frames(tmp_path / "a", "local/a")
    _, b = _frames(tmp_path / "b", "local/b")
    for key in a:
        np.testing.assert_array_equal(np.asarray(a[key]), np.asarray(b[key]), err_msg=key)
    assert not list((tmp_path / "b" / "data").glob("*/.*partial*"))  # no half-written part left


def test_a_killed_driver_leaves_no_output(cluster, synthetic, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    root, labels = synthetic
    out = tmp_path / "out"
    exe = Path(sys.executable).with_name("lerobot-fork")
    address = ray.get_runtime_context().gcs_address
    proc = subprocess.Popen([str(exe), "curate", "--repo-id", "local/syn", "--root", str(root), "--output-repo-id",
                             "local/out", "--output-root", str(out), "--labels", str(labels), "--engine", "ray",
                             "--ray-address", address], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "HF_HUB_OFFLINE": "1"})
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None and not list(tmp_path.glob(".out.partial-*/out/meta")):
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists()


@pytest.mark.parametrize("preset", ["auto", "auto_latent", "paper"])
def test_ray_mines_latents_encoded_by_its_workers_as_the_local_engine_does(cluster, tmp_path, monkeypatch, preset):
    """--space latent on Ray: the workers encode the frames (an actor pool, stream.engine_encoder), the driver
    caches them as the local engine would, and the mined forks and curated frames equal the local engine's."""
    from lerobot_fork.latent.cache import LatentCache
    from lerobot_fork.latent.synthetic_images import write_visual_pairs

    monkeypatch.setattr(stream, "ENCODE_PART", 1)  # one encode job per episode
    monkeypatch.setattr(stream, "MINE_BATCH", 1)
    roots = {}
    for name in ("a", "b"):  # two copies: each engine fills its own latent cache
        roots[name] = tmp_path / f"src_{name}"
        write_visual_pairs(roots[name], 3, steps=48, image_size=24, seed=5, forks=[20, 26, 30])
    labels = tmp_path / "labels.parquet"
    pd.DataFrame({"episode_index": np.arange(6), "success": np.arange(6) % 2 == 0,
                  "pair_id": np.arange(6) // 2}).to_parquet(labels, index=False)
    config = CurateConfig(preset=preset, space="latent", encoder="random_conv", labels=str(labels))
    local = curate("local/visual_pairs", roots["a"], "local/a", tmp_path / "a", config, progress=False)
    far = curate("local/visual_pairs", roots["b"], "local/b", tmp_path / "b", config, progress=False, engine="ray")
    (za,), (zb,) = (list(LatentCache.beside(r).directory.glob("*.npz")) for r in roots.values())
    assert len(np.load(za).files) == len(np.load(zb).files) == 6  # every episode cached (keys differ: by root)
    with np.load(za) as a, np.load(zb) as b:  # batches differ (one episode per job): float tolerance, not bits
        for key in a.files:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-5, atol=1e-6, err_msg=key)
    cols = ["episode_index", "role", "tau_s", "tau_f", "keep_len", "multiplicity"]
    pd.testing.assert_frame_equal(local.table[cols], far.table[cols])
    _, fa = _frames(tmp_path / "a", "local/a")
    _, fb = _frames(tmp_path / "b", "local/b")
    for key in fa:
        np.testing.assert_array_equal(np.asarray(fa[key]), np.asarray(fb[key]), err_msg=key)


def test_ray_curates_a_video_dataset_as_the_local_engine_does(cluster, tmp_path, monkeypatch):
    """Video features on Ray: the data parts and the video files (one job per source mp4) on the workers, their
    metadata and stats in meta/episodes and stats.json exactly where the local engine puts them."""
    from lerobot_fork.curation.engines import RayEngine
    from lerobot_fork.testing import write_plain_lerobot_dataset

    monkeypatch.setattr(stream, "WRITE_PART", 2)  # several data files
    sent = []  # (job, items) given to the Ray actor pool
    imap = RayEngine.imap

    def recorded_imap(self, factory, fn, items, **kw):
        items = list(items)
        sent.append((fn, items))
        return imap(self, factory, fn, items, **kw)

    monkeypatch.setattr(RayEngine, "imap", recorded_imap)
    root = tmp_path / "src"
    write_plain_lerobot_dataset(root, "local/vid", pairs=3, seed=2, video=True, file_episodes=2)
    config = CurateConfig(preset="paper")
    local = curate("local/vid", root, "local/a", tmp_path / "a", config, progress=False)
    far = curate("local/vid", root, "local/b", tmp_path / "b", config, progress=False, engine="ray")
    pd.testing.assert_frame_equal(local.table, far.table)
    units = [unit for fn, items in sent if fn is stream._video_job for unit in items]
    assert len(list((root / "videos").rglob("*.mp4"))) == len(units) == 3  # a job per source file, on the actors
    for path in ("meta/stats.json", "meta/lerobot_fork_truncation.parquet"):
        assert (tmp_path / "a" / path).read_bytes() == (tmp_path / "b" / path).read_bytes(), path
    videos = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a" / "videos").rglob("*.mp4"))
    assert videos and videos == sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b" / "videos").rglob("*.mp4"))
    for path in videos:
        assert (tmp_path / "a" / path).read_bytes() == (tmp_path / "b" / path).read_bytes(), path
    ds_a, a = _frames(tmp_path / "a", "local/a")
    ds_b, b = _frames(tmp_path / "b", "local/b")
    for key in a:
        np.testing.assert_array_equal(np.asarray(a[key]), np.asarray(b[key]), err_msg=key)
    _assert_same_episode_rows(ds_a, ds_b)
    item_a, item_b = ds_a[len(ds_a) - 1], ds_b[len(ds_b) - 1]  # the last frame, decoded from the cut video
    np.testing.assert_array_equal(item_a["observation.images.top"].numpy(), item_b["observation.images.top"].numpy())


def test_a_gpu_pass_on_a_cluster_without_gpus_is_a_clear_error(cluster):
    from lerobot_fork.curation.engines import RayEngine
    from lerobot_fork.errors import ForkError

    with RayEngine() as engine, pytest.raises(ForkError, match="0 GPUs"):
        list(engine.imap(dict, lambda context, item: item, [1], gpus=1))


def test_passes_with_other_factories_run_on_the_same_actors_each_with_its_own_context(cluster):
    """The actors start with the engine and live across passes; each job runs on its own pass's context, in
    item order, however the jobs were spread over the actors."""
    import functools
    import os

    from lerobot_fork.curation.engines import RayEngine

    def job(context, item):
        return context["name"], item, os.getpid()

    with RayEngine(workers=2) as engine:
        first = list(engine.imap(functools.partial(dict, name="a"), job, range(9)))
        second = list(engine.imap(functools.partial(dict, name="b"), job, range(7)))
        again = list(engine.imap(functools.partial(dict, name="a"), job, range(3)))
    assert [(name, item) for name, item, _ in first] == [("a", k) for k in range(9)]
    assert [(name, item) for name, item, _ in second] == [("b", k) for k in range(7)]
    assert [(name, item) for name, item, _ in again] == [("a", k) for k in range(3)]
    pids = {pid for *_, pid in first + second + again}
    assert len(pids) <= 2 and os.getpid() not in pids


def test_a_failed_job_stops_the_other_jobs_before_the_error_reaches_the_caller(cluster, tmp_path):
    """When a job raises, the jobs queued or running beside it are stopped before imap raises, so none of them
    writes after the caller has cleaned up (curate removes its staging folder as the error passes)."""
    import time

    from lerobot_fork.curation.engines import RayEngine

    def job(folder, item):
        if item == 0:
            raise ValueError("part 0 is bad")
        time.sleep(2)
        (tmp_path / f"{item}.done").write_text("late")

    with RayEngine(workers=2) as engine:
        # both actors up first: one actor starting seconds after the other (a loaded machine) would run the
        # other's jobs to their end before job 0 has even started, and nothing would be left to stop
        assert list(engine.imap(dict, lambda context, item: item, range(4))) == [0, 1, 2, 3]
        with pytest.raises(ValueError, match="part 0 is bad"):
            list(engine.imap(dict, job, range(6)))
        time.sleep(4)  # long enough for every job sent to have finished, had it not been stopped
        assert not list(tmp_path.glob("*.done"))
        assert list(engine.imap(dict, lambda context, item: item, range(3))) == [0, 1, 2]  # actors started again
