import dataclasses
import os

import numpy as np
import pytest

from lerobot_fork.latent.cache import LatentCache, dataset_fingerprint, latent_cache_key
from lerobot_fork.latent.encoders import get_encoder


@pytest.fixture(scope="module")
def spec():
    return get_encoder("random_conv", seed=0).spec


def _latents(seed, episodes, t=5, z=3):
    rng = np.random.default_rng(seed)
    return {ep: rng.normal(size=(t + ep, z)).astype(np.float32) for ep in episodes}


def test_key_changes_with_every_part(spec):
    base, _ = latent_cache_key(spec, "cam", True, "fp")
    other_weights = dataclasses.replace(spec, weights_sha256="0" * 64)
    other_pre = dataclasses.replace(spec, preprocessing=dataclasses.replace(spec.preprocessing, resize=(32, 32)))
    variants = [
        latent_cache_key(other_weights, "cam", True, "fp"),
        latent_cache_key(other_pre, "cam", True, "fp"),
        latent_cache_key(dataclasses.replace(spec, name="resnet18"), "cam", True, "fp"),
        latent_cache_key(spec, "cam2", True, "fp"),
        latent_cache_key(spec, "cam", False, "fp"),
        latent_cache_key(spec, "cam", True, "fp2"),
    ]
    keys = [k for k, _ in variants]
    assert base not in keys and len(set(keys)) == len(keys)
    # where the weights came from is not part of it
    assert latent_cache_key(dataclasses.replace(spec, weights_file="/elsewhere"), "cam", True, "fp")[0] == base


def test_store_then_load_round_trip_and_merge(tmp_path, spec):
    cache = LatentCache(tmp_path / "latents")
    key, identity = latent_cache_key(spec, "cam", True, "fp")
    assert cache.load(key, [0, 1]) == {}
    first = _latents(0, [0, 1])
    cache.store(key, identity, first)
    got = cache.load(key, [0, 1, 2])
    assert set(got) == {0, 1}
    np.testing.assert_array_equal(got[1], first[1])
    second = _latents(1, [2])
    cache.store(key, identity, second)  # merged, not replaced
    got = cache.load(key, [0, 1, 2])
    assert set(got) == {0, 1, 2}
    np.testing.assert_array_equal(got[0], first[0])
    np.testing.assert_array_equal(got[2], second[2])
    manifest = cache.manifest(key)
    assert manifest["episodes"] == [0, 1, 2] and manifest["dim"] == 3 and manifest["camera"] == "cam"
    assert manifest["encoder"]["weights_sha256"] == spec.weights_sha256
    assert sorted(os.listdir(cache.directory)) == [f"{key}.json", f"{key}.npz"]  # no temp files left


def test_store_prunes_entries_of_another_state_of_the_same_dataset(tmp_path, spec):
    cache = LatentCache(tmp_path / "shared")
    old_key, old_id = latent_cache_key(spec, "cam", True, "old")
    new_key, new_id = latent_cache_key(spec, "cam", True, "new")
    keep_key, keep_id = latent_cache_key(spec, "cam2", True, "new")
    other_key, other_id = latent_cache_key(spec, "cam", True, "other dataset")
    cache.store(old_key, old_id, _latents(0, [0]), dataset_root=tmp_path / "a")
    cache.store(keep_key, keep_id, _latents(0, [0]), dataset_root=tmp_path / "a")
    cache.store(other_key, other_id, _latents(0, [0]), dataset_root=tmp_path / "b")
    cache.store(new_key, new_id, _latents(0, [0]), dataset_root=tmp_path / "a")
    assert cache.manifest(old_key) is None and not cache.entry_paths(old_key)[0].exists()
    assert cache.load(keep_key, [0]) and cache.load(new_key, [0])
    assert cache.load(other_key, [0])  # another dataset sharing the directory keeps its entry


def test_a_corrupt_entry_is_a_miss(tmp_path, spec):
    cache = LatentCache(tmp_path)
    key, identity = latent_cache_key(spec, "cam", True, "fp")
    cache.store(key, identity, _latents(0, [0]))
    cache.entry_paths(key)[0].write_bytes(b"garbage")
    with pytest.warns(UserWarning, match="unreadable"):
        assert cache.load(key, [0]) == {}


def test_fingerprint_follows_the_data_not_the_cache(visual_dataset):
    root, _ = visual_dataset
    before = dataset_fingerprint(root)
    LatentCache.beside(root).store("k", {"dataset_fingerprint": before}, _latents(0, [0]))
    assert dataset_fingerprint(root) == before  # writing latents/ does not change it
    data_file = next((root / "data").rglob("*.parquet"))
    st = data_file.stat()
    os.utime(data_file, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    assert dataset_fingerprint(root) != before
