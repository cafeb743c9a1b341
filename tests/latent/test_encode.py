import numpy as np
import pytest
import torch

from lerobot_fork.errors import ForkError
from lerobot_fork.latent.encode import encode_camera, episode_rows, iter_episode_frames
from lerobot_fork.latent.encoders import get_encoder
from lerobot_fork.latent.observation_space import open_dataset
from lerobot_fork.latent.synthetic_images import render_scene

CAM = "observation.images.agentview"


@pytest.fixture(scope="module")
def dataset(visual_pairs_root):
    return open_dataset(visual_pairs_root[0])


@pytest.fixture(scope="module")
def encoder():
    return get_encoder("random_conv", seed=0)


def test_frames_come_in_order_in_chunks(dataset):
    start, stop = episode_rows(dataset, 1)
    chunks = list(iter_episode_frames(dataset, 1, CAM, chunk=10))
    assert [len(c) for c in chunks] == [10] * 6 + [4] and stop - start == 64
    frames = torch.cat(chunks)
    assert frames.shape == (64, 3, 32, 32) and frames.dtype == torch.float32 and 0 <= frames.min() <= frames.max() <= 1
    direct = dataset[start + 17][CAM]  # lerobot's own item for the same frame
    torch.testing.assert_close(frames[17], direct)


def test_batches_across_episodes_give_the_same_latents(dataset, encoder):
    small = encode_camera(dataset, encoder, [0, 1, 2], CAM, batch_size=7, progress=False)
    large = encode_camera(dataset, encoder, [0, 1, 2], CAM, batch_size=200, progress=False)
    assert small.images == 3 * 64 and small.images_per_second > 0
    for ep in (0, 1, 2):
        assert small.latents[ep].shape == (64, 512)
        np.testing.assert_allclose(small.latents[ep], large.latents[ep], rtol=1e-4, atol=1e-5)


def test_l2_normalization_is_per_frame_and_optional(dataset, encoder):
    on = encode_camera(dataset, encoder, [0], CAM, l2_normalize=True, progress=False).latents[0]
    off = encode_camera(dataset, encoder, [0], CAM, l2_normalize=False, progress=False).latents[0]
    np.testing.assert_allclose(np.linalg.norm(on, axis=1), 1.0, rtol=1e-5)
    assert not np.allclose(np.linalg.norm(off, axis=1), 1.0)
    np.testing.assert_allclose(on, off / np.linalg.norm(off, axis=1, keepdims=True), rtol=1e-5)


def test_unknown_episode_or_camera_is_bad_input(dataset, encoder):
    with pytest.raises(ForkError) as err:
        encode_camera(dataset, encoder, [99], CAM, progress=False)
    assert err.value.episode == 99
    from lerobot_fork.latent.encode import check_cameras

    with pytest.raises(ForkError) as err:
        check_cameras(dataset, ["observation.images.wrist"])
    assert err.value.key == "observation.images.wrist"


def test_video_features_are_decoded(tmp_path, encoder):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "observation.state": {"dtype": "float32", "shape": (2,), "names": None},
        CAM: {"dtype": "video", "shape": (32, 32, 3), "names": ["height", "width", "channels"]},
        "action": {"dtype": "float32", "shape": (2,), "names": None},
    }
    ds = LeRobotDataset.create("local/video", fps=10, features=features, root=tmp_path / "video", use_videos=True)
    images = []
    for ep in range(2):
        for t in range(15):
            img = render_scene(np.array([0.1 + 0.05 * t, 0.5]), np.array([0.5, 0.2 + 0.3 * ep]),
                               np.array([0.8, 0.8]), 32)
            images.append(img)
            ds.add_frame({"observation.state": np.zeros(2, np.float32), CAM: img,
                          "action": np.zeros(2, np.float32), "task": "t"})
        ds.save_episode()
    ds.finalize()
    ds = open_dataset(tmp_path / "video")
    frames = torch.cat(list(iter_episode_frames(ds, 1, CAM, chunk=4)))
    truth = torch.from_numpy(np.stack(images[15:])).permute(0, 3, 1, 2).float() / 255
    assert frames.shape == truth.shape
    assert (frames - truth).abs().mean() < 0.05  # lossy codec, same frames in the same order
    z = encode_camera(ds, encoder, [0, 1], CAM, batch_size=8, progress=False).latents
    assert z[0].shape == z[1].shape == (15, 512)
