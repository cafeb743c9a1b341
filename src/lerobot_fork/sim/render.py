"""Second pass of `generate can-paired --images`: render agentview and eye-in-hand frames from the stored
simulator states (MuJoCo offscreen; MUJOCO_GL=egl renders on CPU through Mesa), in parallel workers, and add
them as obs/<camera>_image and next_obs/<camera>_image [T, H, W, 3] uint8, upright as robomimic stores them.

As robomimic's dataset_states_to_obs does, each demo's scene is rebuilt from its model_file, obs[t] is rendered
at states[t], and next_obs[t] is obs[t + 1], except the last, rendered after replaying the last action."""

from __future__ import annotations

import os

import numpy as np

from lerobot_fork.sim.robosuite_can import CAMERAS

_RENDER_ENV = None
_RENDER_XML = None


def image_key(camera: str) -> str:
    return f"{camera}_image"


def _render_env(cameras: tuple[str, ...], size: int):
    global _RENDER_ENV
    if _RENDER_ENV is None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        from lerobot_fork.sim.robosuite_can import make_can_env

        _RENDER_ENV = make_can_env(render_cameras=list(cameras), image_size=size)
    return _RENDER_ENV


def _frames(obs: dict, cameras: tuple[str, ...]) -> dict[str, np.ndarray]:
    return {image_key(c): np.ascontiguousarray(obs[image_key(c)][::-1]) for c in cameras}  # flip to upright


def render_demo(env, model_xml: str | None, states: np.ndarray, last_action: np.ndarray, cameras=CAMERAS):
    """obs and next_obs images of one demo: ({key: [T, H, W, 3]}, {key: [T, H, W, 3]}) uint8."""
    global _RENDER_XML
    from lerobot_fork.sim.robosuite_can import reset_to

    if model_xml is not None and model_xml != _RENDER_XML:
        env.reset_from_xml_string(env.edit_model_xml(model_xml))
        _RENDER_XML = model_xml
    cameras = tuple(cameras)
    seq = [_frames(reset_to(env, s, settle_sensors=False), cameras) for s in states]  # T x {key: [H, W, 3]}
    reset_to(env, states[-1], settle_sensors=False)
    last = _frames(env.step(np.asarray(last_action))[0], cameras)
    obs = {k: np.stack([f[k] for f in seq]) for k in seq[0]}  # key -> [T, H, W, 3]
    next_obs = {k: np.concatenate([obs[k][1:], last[k][None]]) for k in obs}
    return obs, next_obs


def _render_job(job):
    name, model_xml, states, last_action, cameras, size = job
    env = _render_env(cameras, size)
    return name, *render_demo(env, model_xml, states, last_action, cameras)


def _quiet_worker():
    import logging

    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)


def add_images(
    path, *, workers: int = 1, cameras=CAMERAS, size: int = 84, compression: str | None = "gzip", progress=True
) -> int:
    """Render every demo of the RoboMimic file at `path` (modified in place: the generator's own temp file)
    and return the number of frames rendered."""
    import h5py
    from tqdm import tqdm

    from lerobot_fork.sim.robomimic_file import COMPRESS_MIN_BYTES

    cameras = tuple(cameras)
    with h5py.File(path, "r") as f:
        names = sorted(f["data"].keys(), key=lambda n: int(n.split("_")[-1]))

    def jobs():
        with h5py.File(path, "r") as f:
            for n in names:
                demo = f["data"][n]
                xml = demo.attrs.get("model_file")
                yield n, xml, demo["states"][()], demo["actions"][-1], cameras, size

    frames = 0
    job_list = list(jobs())
    if workers <= 1:
        _quiet_worker()
        results = map(_render_job, job_list)
        pool = None
    else:
        import multiprocessing

        pool = multiprocessing.get_context("spawn").Pool(workers, initializer=_quiet_worker)
        results = pool.imap(_render_job, job_list, chunksize=2)  # a pair's demos share one scene load
    try:
        with h5py.File(path, "a") as f:
            for name, obs, next_obs in tqdm(results, total=len(job_list), desc="render", disable=not progress):
                for group_name, images in (("obs", obs), ("next_obs", next_obs)):
                    group = f["data"][name][group_name]
                    for key, array in images.items():
                        kw = {"compression": compression, "chunks": (1, *array.shape[1:])} if compression else {}
                        if array.nbytes < COMPRESS_MIN_BYTES:
                            kw = {}
                        group.create_dataset(key, data=array, **kw)
                frames += len(next(iter(obs.values()))) * len(cameras)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return frames
