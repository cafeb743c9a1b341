import importlib.util

import numpy as np
import pytest
import torch
import torchvision

from lerobot_fork.errors import ForkError
from lerobot_fork.latent.encoders import (
    ENCODERS,
    Preprocessing,
    file_sha256,
    get_encoder,
    list_encoders,
    resize_and_crop,
)


@pytest.fixture
def empty_torch_home(tmp_path, monkeypatch):
    """No cached weights anywhere: $TORCH_HOME points at an empty folder."""
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch_home"))
    return tmp_path / "torch_home"


def _images(seed=0, n=4, size=32):
    return np.random.default_rng(seed).integers(0, 256, size=(n, 3, size, size), dtype=np.uint8)


def test_registry_lists_every_issue_encoder():
    assert {"random_conv", "resnet18", "resnet34", "dinov2_vits14", "r3m_resnet18"} <= set(list_encoders())
    assert set(list_encoders()) == set(ENCODERS)


def test_random_conv_is_seeded_and_declares_its_spec():
    a, b, c = get_encoder("random_conv", seed=0), get_encoder("random_conv", seed=0), get_encoder("random_conv", seed=1)
    x = _images()
    za, zb, zc = a.encode(x), b.encode(x), c.encode(x)
    assert za.shape == (4, a.spec.output_dim) == (4, 512) and za.dtype == np.float32
    np.testing.assert_array_equal(za, zb)
    assert not np.allclose(za, zc)
    assert a.spec.weights_sha256 == b.spec.weights_sha256 != c.spec.weights_sha256
    assert a.spec.input_size == (64, 64) and a.spec.preprocessing.mean == (0.5, 0.5, 0.5)


def test_random_conv_leaves_the_global_torch_rng_alone():
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    get_encoder("random_conv", seed=7)
    np.testing.assert_array_equal(torch.rand(3).numpy(), expected.numpy())


def test_uint8_and_float_images_give_the_same_latents():
    enc = get_encoder("random_conv")
    x = _images(1)
    np.testing.assert_allclose(enc.encode(x), enc.encode(torch.from_numpy(x).float() / 255), rtol=1e-5, atol=1e-6)


def test_grayscale_frames_are_repeated_to_three_channels():
    enc = get_encoder("random_conv")
    gray = _images(2)[:, :1]
    np.testing.assert_allclose(enc.encode(gray), enc.encode(np.repeat(gray, 3, axis=1)), atol=1e-6)


@pytest.mark.parametrize("bad", [np.zeros((3, 32, 32), np.uint8), np.zeros((2, 4, 8, 8), np.uint8),
                                 np.full((1, 3, 8, 8), 2.0, np.float32), np.zeros((1, 3, 8, 8), np.int32)])
def test_bad_images_are_refused(bad):
    with pytest.raises(ForkError):
        get_encoder("random_conv").encode(bad)


def test_resize_shorter_side_then_center_crop():
    x = torch.zeros(1, 3, 84, 168)
    x[..., :, 84:] = 1.0  # right half bright
    out = resize_and_crop(x, Preprocessing(resize=128, crop=(112, 112), mean=(0,) * 3, std=(1,) * 3))
    assert out.shape == (1, 3, 112, 112)  # 84x168 -> 128x256 -> crop 112x112 around the centre
    assert out[..., :, :50].max() < 0.05 and out[..., :, 62:].min() > 0.95


def test_missing_resnet_weights_say_which_file_to_put_where(empty_torch_home):
    with pytest.raises(ForkError) as err:
        get_encoder("resnet18")
    message = str(err.value)
    assert "resnet18-f37072fd.pth" in message
    assert str(empty_torch_home / "hub" / "checkpoints") in message and "--encoder-weights" in message
    assert not (empty_torch_home / "hub" / "checkpoints" / "resnet18-f37072fd.pth").exists()  # nothing fetched


def test_missing_explicit_weights_file_names_it(tmp_path):
    with pytest.raises(ForkError, match="not found") as err:
        get_encoder("resnet34", weights=tmp_path / "nope.pth")
    assert err.value.file == str(tmp_path / "nope.pth")


@pytest.fixture(scope="module")
def resnet18_state():
    torch.manual_seed(0)
    return torchvision.models.resnet18(weights=None).state_dict()


def test_resnet18_loads_a_local_state_dict_and_hashes_the_file(tmp_path, resnet18_state):
    path = tmp_path / "resnet18-f37072fd.pth"
    torch.save(resnet18_state, path)  # the torchvision layout, fc included
    enc = get_encoder("resnet18", weights=path, image_size=84)
    assert enc.spec.weights_sha256 == file_sha256(path) and enc.spec.weights_file == str(path)
    assert enc.spec.input_size == (84, 84) and enc.spec.output_dim == 512
    torch.testing.assert_close(enc.module.conv1.weight, resnet18_state["conv1.weight"])
    assert enc.encode(_images(n=2)).shape == (2, 512)


def test_resnet18_found_in_torch_home(empty_torch_home, resnet18_state):
    ckpt = empty_torch_home / "hub" / "checkpoints"
    ckpt.mkdir(parents=True)
    torch.save(resnet18_state, ckpt / "resnet18-f37072fd.pth")
    assert get_encoder("resnet18").spec.weights_file == str(ckpt / "resnet18-f37072fd.pth")


def test_a_checkpoint_of_the_wrong_architecture_is_refused(tmp_path, resnet18_state):
    path = tmp_path / "r18.pth"
    torch.save(resnet18_state, path)
    with pytest.raises(ForkError, match="does not fit") as err:
        get_encoder("resnet34", weights=path)
    assert err.value.file == str(path)


def test_an_unreadable_checkpoint_is_refused(tmp_path):
    path = tmp_path / "junk.pth"
    path.write_bytes(b"not a checkpoint")
    with pytest.raises(ForkError, match="cannot read checkpoint"):
        get_encoder("resnet18", weights=path)


def test_r3m_checkpoint_layout_is_unwrapped(tmp_path, resnet18_state):
    # R3M's model.pt: {"r3m": {"module.convnet.<resnet key>": ..., "module.lang_enc...": ...}}, no fc.
    r3m = {f"module.convnet.{k}": v for k, v in resnet18_state.items() if not k.startswith("fc.")}
    r3m["module.lang_rew.pred.0.weight"] = torch.zeros(2, 2)
    path = tmp_path / "model.pt"
    torch.save({"r3m": r3m}, path)
    enc = get_encoder("r3m_resnet18", weights=path)
    torch.testing.assert_close(enc.module.layer4[1].conv2.weight, resnet18_state["layer4.1.conv2.weight"])
    assert enc.spec.preprocessing.resize == 256 and enc.spec.preprocessing.crop == (224, 224)


def test_missing_r3m_weights_point_at_the_release_file(empty_torch_home):
    with pytest.raises(ForkError, match="r3m_18/model.pt"):
        get_encoder("r3m_resnet18")


def test_custom_module_with_checkpoint(tmp_path):
    torch.manual_seed(1)
    net = torchvision.models.resnet18(weights=None)
    path = tmp_path / "net.pt"
    torch.save({"state_dict": net.state_dict()}, path)
    name = "module:lerobot_fork.latent.encoders:RandomConvEncoder"  # any importable nn.Module class
    with pytest.raises(ForkError, match="does not fit"):
        get_encoder(name, weights=path)
    enc = get_encoder("module:torchvision.models:resnet18", weights=path, image_size=64)
    assert enc.spec.output_dim == 1000  # probed: resnet18() has the 1000-way head
    with pytest.raises(ForkError, match="does not fit"):
        get_encoder("module:torchvision.models:resnet34", weights=path)


def test_custom_module_needs_a_checkpoint_and_a_valid_name():
    with pytest.raises(ForkError, match="needs its checkpoint"):
        get_encoder("module:torchvision.models:resnet18")
    with pytest.raises(ForkError, match="module:<import.path>:<attr>"):
        get_encoder("module:torchvision.models")
    with pytest.raises(ForkError, match="cannot import"):
        get_encoder("module:no_such_package_xyz:Net", weights="x")


def test_unknown_encoder_lists_the_known_ones():
    with pytest.raises(ForkError, match="random_conv"):
        get_encoder("resnet1000")


def test_random_init_builds_the_architecture_without_weights(empty_torch_home):
    enc = get_encoder("resnet18", random_init=True, image_size=84)
    assert enc.spec.weights_sha256.startswith("random-init:") and enc.spec.weights_file is None
    assert enc.encode(_images(n=1)).shape == (1, 512)


@pytest.mark.skipif(importlib.util.find_spec("timm") is not None, reason="timm installed: the architecture exists")
def test_dinov2_without_timm_or_hub_dir_says_what_to_install(empty_torch_home):
    with pytest.raises(ForkError, match="install timm"):
        get_encoder("dinov2_vits14")


def test_dinov2_image_size_must_be_a_multiple_of_14():
    with pytest.raises(ForkError, match="multiple of 14"):
        get_encoder("dinov2_vits14", image_size=100)


def test_cuda_device_refused_without_cuda():
    if torch.cuda.is_available():
        pytest.skip("CUDA is available here")
    with pytest.raises(ForkError, match="CUDA"):
        get_encoder("random_conv", device="cuda")


def test_name_suffix_sets_the_input_side():
    assert get_encoder("random_conv@48").spec.input_size == (48, 48)
    assert get_encoder("random_conv@48").spec.name == "random_conv"
    with pytest.raises(ForkError, match="names input side"):
        get_encoder("random_conv@48", image_size=32)
