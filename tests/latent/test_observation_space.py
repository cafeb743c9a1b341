import hashlib

import numpy as np
import pytest

from lerobot_fork.core import MinerConfig, mine_pair
from lerobot_fork.errors import ForkError
from lerobot_fork.latent import observation_space
from lerobot_fork.latent.cache import CACHE_DIRNAME
from lerobot_fork.latent.observation_space import (
    episode_actions,
    episode_observations,
    open_dataset,
    scale_blocks,
)

CAM = "observation.images.agentview"


@pytest.fixture
def count_encodes(monkeypatch):
    """Count encode_camera calls (episodes encoded) made by episode_observations."""
    calls = []
    real = observation_space.encode_camera

    def spy(dataset, encoder, episodes, camera, **kw):
        calls.append((camera, list(episodes)))
        return real(dataset, encoder, episodes, camera, **kw)

    monkeypatch.setattr(observation_space, "encode_camera", spy)
    return calls


def _dataset_files_digest(root):
    digest = hashlib.sha256()
    for path in sorted(p for p in root.rglob("*") if p.is_file() and CACHE_DIRNAME not in p.relative_to(root).parts):
        st = path.stat()
        digest.update(f"{path.relative_to(root)}:{st.st_mtime_ns}:".encode() + path.read_bytes())
    return digest.hexdigest()


def test_state_space_is_state_and_environment_state(visual_dataset):
    root, _ = visual_dataset
    obs = episode_observations(root, episode_indices=[1, 2])
    ds = open_dataset(root)
    rows = ds.hf_dataset.select_columns(["observation.state"]).with_format("numpy")[64:128]
    assert set(obs) == {1, 2} and obs[1].shape == (64, 2) and obs[1].dtype == np.float64
    np.testing.assert_allclose(obs[1], rows["observation.state"])
    assert not (root / CACHE_DIRNAME).exists()  # the state space encodes nothing


@pytest.mark.parametrize("config", [MinerConfig(), MinerConfig(use_action=False)], ids=["paper", "no_action_term"])
def test_latent_mining_finds_the_planted_visual_fork(visual_dataset, config):
    # Without the action term the score sees only d_o and d_+, so the fork must come from the latents
    # (constant observations miss it by 24-34 steps here). The chunk window looks up to H - 1 steps ahead,
    # so the mined fork may precede the planted one by up to one chunk.
    root, pairs = visual_dataset
    obs = episode_observations(root, space="latent", encoder="random_conv", progress=False)
    act = episode_actions(open_dataset(root), list(obs))
    for pair in pairs:
        s, f = pair.success_episode, pair.failure_episode
        fork = mine_pair(obs[s], act[s], obs[f], act[f], config, pair_id=s)
        assert -config.chunk <= fork.tau_f - pair.fork <= 2, (pair, fork.tau_f)
        gap = np.linalg.norm(obs[s] - obs[f], axis=1)  # the latents see the divergence
        assert gap[pair.fork + 10 :].mean() > 5 * gap[: pair.fork].mean()


def test_latents_are_cached_and_reused(visual_dataset, count_encodes, capsys):
    root, _ = visual_dataset
    first = episode_observations(root, space="latent", encoder="random_conv", episode_indices=[0, 1])
    assert count_encodes == [(CAM, [0, 1])]
    assert "frames/s" in capsys.readouterr().err  # throughput printed
    again = episode_observations(root, space="latent", encoder="random_conv", episode_indices=[1, 0])
    assert len(count_encodes) == 1  # nothing re-encoded
    assert "from cache" in capsys.readouterr().err
    for ep in (0, 1):
        np.testing.assert_array_equal(first[ep], again[ep])
    more = episode_observations(root, space="latent", encoder="random_conv", episode_indices=[0, 1, 2, 3],
                                progress=False)
    assert count_encodes[-1] == (CAM, [2, 3])  # only the new episodes
    np.testing.assert_array_equal(more[0], first[0])


@pytest.mark.parametrize("change", [{"seed": 1}, {"l2_normalize": False}, {"image_size": 48}])
def test_a_changed_key_invalidates_the_cache(visual_dataset, count_encodes, change):
    root, _ = visual_dataset
    base = episode_observations(root, space="latent", encoder="random_conv", episode_indices=[0], progress=False)
    changed = episode_observations(root, space="latent", encoder="random_conv", episode_indices=[0],
                                   progress=False, **change)
    assert len(count_encodes) == 2 and not np.allclose(base[0], changed[0])
    assert len(list((root / CACHE_DIRNAME).glob("*.npz"))) == 2  # both states of the key kept


def test_a_changed_dataset_invalidates_and_prunes_the_cache(visual_dataset, count_encodes):
    import os

    root, _ = visual_dataset
    episode_observations(root, space="latent", encoder="random_conv", episode_indices=[0], progress=False)
    data_file = next((root / "data").rglob("*.parquet"))
    st = data_file.stat()
    os.utime(data_file, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))  # the data was rewritten
    episode_observations(root, space="latent", encoder="random_conv", episode_indices=[0], progress=False)
    assert len(count_encodes) == 2
    assert len(list((root / CACHE_DIRNAME).glob("*.npz"))) == 1  # the stale entry is gone


def test_cache_off_writes_nothing(visual_dataset, count_encodes):
    root, _ = visual_dataset
    for _ in range(2):
        episode_observations(root, space="latent", encoder="random_conv", episode_indices=[0], cache=False,
                             progress=False)
    assert len(count_encodes) == 2 and not (root / CACHE_DIRNAME).exists()


def test_caching_leaves_the_dataset_loadable_and_unchanged(visual_dataset):
    root, _ = visual_dataset
    before = _dataset_files_digest(root)
    meta_before = open_dataset(root).meta.info
    episode_observations(root, space="latent", encoder="random_conv", progress=False)
    assert (root / CACHE_DIRNAME).is_dir()
    assert _dataset_files_digest(root) == before
    reloaded = open_dataset(root)
    assert reloaded.meta.info == meta_before and reloaded.num_frames == 4 * 64
    assert reloaded[5][CAM].shape == (3, 32, 32)


def test_several_cameras_are_concatenated_in_order(visual_dataset, monkeypatch):
    root, _ = visual_dataset
    one = episode_observations(root, space="latent", encoder="random_conv", cameras=[CAM], episode_indices=[0],
                               progress=False)
    two = episode_observations(root, space="latent", encoder="random_conv", cameras=[CAM, CAM],
                               episode_indices=[0], progress=False)
    assert two[0].shape == (64, 1024)
    np.testing.assert_array_equal(two[0][:, 512:], one[0])
    with pytest.raises(ForkError) as err:
        episode_observations(root, space="latent", encoder="random_conv", cameras=["observation.images.top"])
    assert err.value.key == "observation.images.top"


def test_hybrid_blocks_are_scaled_to_their_weights(visual_dataset):
    root, _ = visual_dataset
    obs = episode_observations(root, space="hybrid", encoder="random_conv", latent_weight=0.25, progress=False)
    frames = np.concatenate(list(obs.values()))  # [N, 2 + 512]
    state, latent = frames[:, :2], frames[:, 2:]
    assert frames.shape[1] == 2 + 512
    np.testing.assert_allclose(np.mean(np.sum(state**2, axis=1)), 0.75, rtol=1e-6)
    np.testing.assert_allclose(np.mean(np.sum(latent**2, axis=1)), 0.25, rtol=1e-5)
    np.testing.assert_allclose(frames.mean(axis=0), 0.0, atol=1e-6)


def test_scale_blocks_handles_a_constant_block():
    out = scale_blocks([{0: np.ones((3, 2))}, {0: np.arange(3.0)[:, None]}], [0.5, 0.5])[0]
    np.testing.assert_array_equal(out[:, :2], 0.0)
    np.testing.assert_allclose(np.mean(out[:, 2] ** 2), 0.5)


def test_bad_requests_are_bad_input(visual_dataset, tmp_path, monkeypatch):
    root, _ = visual_dataset
    with pytest.raises(ForkError, match="space must be one of"):
        episode_observations(root, space="pixels")
    with pytest.raises(ForkError, match="needs an encoder"):
        episode_observations(root, space="latent")
    with pytest.raises(ForkError, match="meta/info.json"):
        episode_observations(tmp_path / "nowhere")
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "empty_torch_home"))
    with pytest.raises(ForkError, match="resnet18-f37072fd.pth"):
        episode_observations(root, space="latent", encoder="resnet18")


def test_auto_latent_dates_a_visual_fork_from_the_latents_alone(visual_dataset):
    # actions zeroed: only the random_conv latents can show the forks; auto_latent's phase projection, learned on
    # the two successes, dates each within 2 steps of the planted one
    from lerobot_fork.core import get_preset
    from lerobot_fork.core.detectors import mine_auto

    root, pairs = visual_dataset
    obs = episode_observations(root, space="latent", encoder="random_conv", progress=False)
    arrays = []
    for pair in pairs:
        s, f = pair.success_episode, pair.failure_episode
        arrays.append((obs[s], np.zeros((len(obs[s]), 2)), obs[f], np.zeros((len(obs[f]), 2))))
    forks = mine_auto(arrays, get_preset("auto_latent"))
    err = forks.tau_f - np.array([p.fork for p in pairs])
    assert np.abs(err).max() <= 2 and not forks.fallback.any(), err
    assert forks.calibration.projection.shape[0] == obs[0].shape[1]
