"""Frozen image encoders for latent-space fork mining: a registry of named encoders, each declaring its
preprocessing (resize, crop, normalization) and output size, and loading weights only from local files.

Weights are never fetched unless `download=True` is passed; a missing file raises `ForkError` saying which
file to put where. Names:

- "random_conv": a seeded, randomly initialised small conv net (offline use and tests; no weights file).
- "resnet18", "resnet34": torchvision architectures with ImageNet weights from `weights=FILE` or
  `$TORCH_HOME/hub/checkpoints/resnet18-f37072fd.pth` / `resnet34-b627a593.pth`.
- "dinov2_vits14": DINOv2 ViT-S/14 (CLS token), checkpoint `dinov2_vits14_pretrain.pth`; the architecture
  comes from a local clone of facebookresearch/dinov2 (`$TORCH_HOME/hub/facebookresearch_dinov2_main`) or timm.
- "r3m_resnet18": R3M ResNet-18 from its `model.pt` (state dict under "r3m", keys "module.convnet.*").
- "module:<import.path>:<attr>": any user `nn.Module` (an instance, or a class / factory called without
  arguments) with a checkpoint (a state dict, or a dict holding one under "state_dict").

>>> enc = get_encoder("random_conv", seed=0)
>>> enc.spec.output_dim, enc.spec.preprocessing.resize
(512, (64, 64))
>>> enc.encode(np.zeros((2, 3, 32, 32), dtype=np.uint8)).shape
(2, 512)
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from lerobot_fork.errors import ForkError

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
MODULE_PREFIX = "module:"


@dataclass(frozen=True)
class Preprocessing:
    """How frames become network input: [0, 1] floats, then resize, center crop, (x - mean) / std."""

    resize: tuple[int, int] | int | None  # (H, W): exact size; int: shorter side (aspect kept); None: keep
    crop: tuple[int, int] | None  # center crop (H, W) after the resize; None: no crop
    mean: tuple[float, float, float]  # per-channel mean subtracted after scaling to [0, 1]
    std: tuple[float, float, float]  # per-channel std divided by

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


@dataclass(frozen=True)
class EncoderSpec:
    """What an encoder is; every field but `weights_file` enters the latent cache key."""

    name: str  # registry name, e.g. "resnet18" or "module:pkg.mod:Net"
    preprocessing: Preprocessing
    output_dim: int  # Z of the latents [B, Z]
    weights_sha256: str  # sha256 of the weights file, or of the state dict for seeded random inits
    weights_file: str | None = None  # where the weights came from (informative only)

    @property
    def input_size(self) -> tuple[int, int] | None:
        """Network input (H, W) when fixed by the preprocessing, else None (follows the frames)."""
        p = self.preprocessing
        if p.crop is not None:
            return p.crop
        return p.resize if isinstance(p.resize, tuple) else None

    def identity(self) -> dict:
        """The fields that decide the latents (the cache key's encoder part)."""
        return {
            "name": self.name,
            "preprocessing": self.preprocessing.to_dict(),
            "output_dim": self.output_dim,
            "weights_sha256": self.weights_sha256,
        }


class FrozenEncoder:
    """An `nn.Module` in eval mode without gradients, plus its spec. `encode` takes uint8 [0, 255] or float
    [0, 1] images [B, C, H, W] (numpy or torch, C = 1 or 3) and returns float32 latents [B, Z]."""

    def __init__(self, module: nn.Module, spec: EncoderSpec, device: str | torch.device = "cpu"):
        self.device = _check_device(device)
        self.module = module.eval().requires_grad_(False).to(self.device)
        self.spec = spec
        p = spec.preprocessing
        self._mean = torch.tensor(p.mean, dtype=torch.float32, device=self.device).view(1, 3, 1, 1)
        self._std = torch.tensor(p.std, dtype=torch.float32, device=self.device).view(1, 3, 1, 1)

    def __repr__(self) -> str:
        return f"FrozenEncoder({self.spec.name!r}, output_dim={self.spec.output_dim}, device={self.device})"

    def preprocess(self, images) -> torch.Tensor:
        """[B, C, H, W] uint8 or float in [0, 1] -> normalized float32 [B, 3, H', W'] on the device."""
        x = torch.as_tensor(images)
        if x.ndim != 4 or x.shape[1] not in (1, 3):
            raise ForkError(f"images must be [B, C, H, W] with C = 1 or 3, got shape {tuple(x.shape)}")
        x = x.to(self.device)
        if x.dtype == torch.uint8:
            x = x.float() / 255.0
        elif x.is_floating_point():
            x = x.float()
            if x.numel() and (x.min() < -1e-3 or x.max() > 1.0 + 1e-3):
                raise ForkError("float images must lie in [0, 1] (uint8 images are scaled by 1/255)")
        else:
            raise ForkError(f"images must be uint8 or float, got {x.dtype}")
        if x.shape[1] == 1:
            x = x.expand(-1, 3, -1, -1)
        x = resize_and_crop(x, self.spec.preprocessing)
        return (x - self._mean) / self._std

    @torch.inference_mode()
    def encode(self, images) -> np.ndarray:
        out = self.module(self.preprocess(images))  # [B, Z] or [B, Z, 1, 1]
        out = out.flatten(1)
        if out.shape[1] != self.spec.output_dim:
            raise ForkError(f"encoder {self.spec.name} returned {out.shape[1]} features, spec says {self.spec.output_dim}")
        return out.float().cpu().numpy()


def resize_and_crop(x: torch.Tensor, p: Preprocessing) -> torch.Tensor:
    """[B, C, H, W] float -> [B, C, H', W'] by bilinear (antialiased) resize, then center crop."""
    h, w = x.shape[-2:]
    if isinstance(p.resize, tuple):
        size = p.resize
    elif isinstance(p.resize, int):
        short = min(h, w)
        size = (round(h * p.resize / short), round(w * p.resize / short))
    else:
        size = (h, w)
    if size != (h, w):
        antialias = size[0] < h or size[1] < w
        x = torch.nn.functional.interpolate(x, size=size, mode="bilinear", align_corners=False, antialias=antialias)
    if p.crop is not None:
        ch, cw = p.crop
        h, w = x.shape[-2:]
        if ch > h or cw > w:
            raise ForkError(f"center crop {p.crop} is larger than the resized frame {(h, w)}")
        top, left = (h - ch) // 2, (w - cw) // 2
        x = x[..., top : top + ch, left : left + cw]
    return x


# ----------------------------------------------------------------------------------------------------------
# Weights: local files only, hashed for the cache key


_SHA_MEMO: dict[tuple[str, int, int], str] = {}


def file_sha256(path: str | Path) -> str:
    """sha256 of a file, memoized per (path, size, mtime) within the process."""
    path = Path(path)
    st = path.stat()
    memo_key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if memo_key not in _SHA_MEMO:
        digest = hashlib.sha256()
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                digest.update(block)
        _SHA_MEMO[memo_key] = digest.hexdigest()
    return _SHA_MEMO[memo_key]


def state_dict_sha256(module: nn.Module) -> str:
    """sha256 over every tensor's name, dtype, shape and bytes: identifies a randomly initialised module."""
    digest = hashlib.sha256()
    for name, tensor in sorted(module.state_dict().items()):
        t = tensor.detach().cpu().contiguous()
        digest.update(f"{name}:{t.dtype}:{tuple(t.shape)}".encode())
        digest.update(t.numpy().tobytes() if t.dtype != torch.bfloat16 else t.float().numpy().tobytes())
    return digest.hexdigest()


def checkpoint_dir() -> Path:
    """Where torch keeps downloaded weights: $TORCH_HOME/hub/checkpoints (default ~/.cache/torch/hub/...)."""
    return Path(torch.hub.get_dir()) / "checkpoints"


def resolve_weights(name: str, weights: str | Path | None, default_file: str | None, url: str | None = None,
                    download: bool = False, where: str | None = None) -> Path:
    """The weights file of encoder `name`: the given path, else `checkpoint_dir()/default_file`, else (only
    with download=True and a known url) downloaded there by torch.hub. Missing -> ForkError saying where."""
    if weights is not None:
        path = Path(weights).expanduser()
        if not path.is_file():
            raise ForkError(f"weights file for encoder {name!r} not found", file=str(path))
        return path
    if default_file is not None:
        path = checkpoint_dir() / default_file
        if path.is_file():
            return path
        if download and url is not None:
            torch.hub.load_state_dict_from_url(url, model_dir=str(checkpoint_dir()), map_location="cpu", progress=True)
            if path.is_file():
                return path
    hint = where or (f"put {default_file} in {checkpoint_dir()}/ ($TORCH_HOME/hub/checkpoints/)" if default_file else "")
    hint = f"{hint} or pass weights=FILE (--encoder-weights FILE)" if hint else "pass weights=FILE (--encoder-weights FILE)"
    if url is not None and not download:
        hint += f"; download=True fetches it from {url}"
    raise ForkError(f"no weights for encoder {name!r}: {hint}")


def load_state_dict_file(path: Path) -> dict:
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - any unreadable checkpoint is bad input
        raise ForkError(f"cannot read checkpoint ({type(err).__name__}: {err})", file=str(path)) from None
    if not isinstance(obj, dict):
        raise ForkError(f"checkpoint holds a {type(obj).__name__}, expected a state dict", file=str(path))
    return obj


def load_into(module: nn.Module, state: dict, path: Path, name: str) -> None:
    """Strict load; a mismatch is bad input, reported with the first missing / unexpected keys."""
    try:
        result = module.load_state_dict(state, strict=False)
    except RuntimeError as err:  # shape mismatches
        raise ForkError(f"checkpoint does not fit encoder {name!r}: {err}", file=str(path)) from None
    if result.missing_keys or result.unexpected_keys:
        raise ForkError(
            f"checkpoint does not fit encoder {name!r}: missing {result.missing_keys[:5]}, "
            f"unexpected {result.unexpected_keys[:5]}",
            file=str(path),
        )


def _seeded(seed: int, build: Callable[[], nn.Module]) -> nn.Module:
    """Build a module under a fixed torch seed without disturbing the caller's global RNG state."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return build()


def _check_device(device) -> torch.device:
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as err:
        raise ForkError(f"bad device {device!r}: {err}") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ForkError(f"device {device!r} asked for, but CUDA is not available here")
    return dev


def _square(image_size: int | None, default: int) -> tuple[int, int]:
    size = default if image_size is None else int(image_size)
    if size < 8:
        raise ForkError(f"image_size must be >= 8, got {size}")
    return (size, size)


# ----------------------------------------------------------------------------------------------------------
# The encoders


class RandomConvEncoder(nn.Module):
    """Three strided conv layers and a 4x4 average pool: [B, 3, H, W] -> [B, 32 * 4 * 4]. Keeps coarse
    spatial layout, so a moved or new bright patch moves the latent."""

    def __init__(self, width: int = 32, grid: int = 4):
        super().__init__()
        self.features = nn.Sequential(
            nn.Conv2d(3, width // 2, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(width // 2, width, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(width, width, 3, stride=1, padding=1), nn.ReLU(),
            nn.AdaptiveAvgPool2d(grid),
        )
        self.output_dim = width * grid * grid

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.features(x).flatten(1)


@dataclass(frozen=True)
class BuildOptions:
    weights: str | Path | None
    seed: int
    image_size: int | None
    download: bool
    random_init: bool


@dataclass(frozen=True)
class EncoderEntry:
    build: Callable[[str, BuildOptions], tuple[nn.Module, EncoderSpec]]
    doc: str


def _build_random_conv(name: str, opt: BuildOptions) -> tuple[nn.Module, EncoderSpec]:
    if opt.weights is not None:
        raise ForkError("encoder 'random_conv' takes no weights file (it is seeded: pass seed=...)")
    module = _seeded(opt.seed, RandomConvEncoder)
    pre = Preprocessing(resize=_square(opt.image_size, 64), crop=None, mean=(0.5,) * 3, std=(0.5,) * 3)
    return module, EncoderSpec(name, pre, module.output_dim, state_dict_sha256(module), None)


_TORCHVISION_FILES = {
    "resnet18": ("resnet18-f37072fd.pth", "https://download.pytorch.org/models/resnet18-f37072fd.pth"),
    "resnet34": ("resnet34-b627a593.pth", "https://download.pytorch.org/models/resnet34-b627a593.pth"),
}


def _torchvision_resnet(arch: str) -> nn.Module:
    import torchvision

    model = getattr(torchvision.models, arch)(weights=None)
    model.fc = nn.Identity()
    return model


def _weights_or_random(name: str, opt: BuildOptions, build: Callable[[], nn.Module], default_file: str | None,
                       url: str | None, load: Callable[[nn.Module, Path], None], where: str | None = None):
    """(module, weights sha256, weights file): seeded random init if asked, else loaded from a local file."""
    if opt.random_init:
        if opt.weights is not None:
            raise ForkError(f"encoder {name!r}: random_init and a weights file exclude each other")
        module = _seeded(opt.seed, build)
        return module, "random-init:" + state_dict_sha256(module), None
    path = resolve_weights(name, opt.weights, default_file, url, opt.download, where)
    module = build()
    load(module, path)
    return module, file_sha256(path), str(path)


def _build_resnet(name: str, opt: BuildOptions) -> tuple[nn.Module, EncoderSpec]:
    default_file, url = _TORCHVISION_FILES[name]

    def load(module, path):
        state = {k: v for k, v in load_state_dict_file(path).items() if not k.startswith("fc.")}
        load_into(module, state, path, name)

    module, sha, file = _weights_or_random(name, opt, lambda: _torchvision_resnet(name), default_file, url, load)
    # Square resize without crop: robot frames are framed on purpose, a center crop would cut the workspace edge.
    pre = Preprocessing(resize=_square(opt.image_size, 224), crop=None, mean=IMAGENET_MEAN, std=IMAGENET_STD)
    return module, EncoderSpec(name, pre, 512, sha, file)


def _r3m_state(raw: dict) -> dict:
    """R3M's model.pt -> a torchvision ResNet state dict: take raw["r3m"], drop the language heads, strip
    the "module." (DataParallel) and "convnet." prefixes."""
    state = raw.get("r3m", raw)
    out = {}
    for key, value in state.items():
        if "lang_enc" in key or "lang_rew" in key:
            continue
        key = key.removeprefix("module.").removeprefix("convnet.")
        if not key.startswith("fc."):
            out[key] = value
    return out


def _build_r3m(name: str, opt: BuildOptions) -> tuple[nn.Module, EncoderSpec]:
    where = (f"put R3M's r3m_18/model.pt (from the facebookresearch/r3m release) at "
             f"{checkpoint_dir()}/r3m_resnet18.pt")

    def load(module, path):
        load_into(module, _r3m_state(load_state_dict_file(path)), path, name)

    module, sha, file = _weights_or_random(name, opt, lambda: _torchvision_resnet("resnet18"),
                                           "r3m_resnet18.pt", None, load, where)
    # R3M's own preprocessing for non-224 frames: Resize(256), CenterCrop(224), ImageNet normalization.
    size = 224 if opt.image_size is None else int(opt.image_size)
    pre = Preprocessing(resize=round(size * 256 / 224), crop=(size, size), mean=IMAGENET_MEAN, std=IMAGENET_STD)
    return module, EncoderSpec(name, pre, 512, sha, file)


_DINOV2_FILE = "dinov2_vits14_pretrain.pth"
_DINOV2_URL = "https://dl.fbaipublicfiles.com/dinov2/dinov2_vits14/dinov2_vits14_pretrain.pth"


def _dinov2_architecture(image_size: int) -> Callable[[], nn.Module]:
    hub_dir = Path(torch.hub.get_dir()) / "facebookresearch_dinov2_main"
    if (hub_dir / "hubconf.py").is_file():
        return lambda: torch.hub.load(str(hub_dir), "dinov2_vits14", source="local", pretrained=False)
    try:
        import timm  # optional dependency, imported only for this encoder
    except ImportError:
        raise ForkError(
            "encoder 'dinov2_vits14' needs its architecture: install timm, or put a clone of "
            f"facebookresearch/dinov2 at {hub_dir}"
        ) from None
    return lambda: timm.create_model("vit_small_patch14_dinov2", pretrained=False, num_classes=0,
                                     img_size=image_size)


def _load_dinov2(module: nn.Module, path: Path, name: str) -> None:
    state = load_state_dict_file(path)
    if type(module).__module__.startswith("timm"):
        from timm.models.vision_transformer import checkpoint_filter_fn  # converts the original layout

        state = checkpoint_filter_fn(state, module)
    load_into(module, state, path, name)


def _build_dinov2(name: str, opt: BuildOptions) -> tuple[nn.Module, EncoderSpec]:
    size = 224 if opt.image_size is None else int(opt.image_size)
    if size % 14:
        raise ForkError(f"dinov2_vits14 needs image_size a multiple of 14, got {size}")
    arch = _dinov2_architecture(size)
    module, sha, file = _weights_or_random(name, opt, arch, _DINOV2_FILE, _DINOV2_URL,
                                           lambda m, p: _load_dinov2(m, p, name))
    pre = Preprocessing(resize=(size, size), crop=None, mean=IMAGENET_MEAN, std=IMAGENET_STD)
    # The hub model and timm's ViT without classifier both return the normed CLS token [B, 384].
    return module, EncoderSpec(name, pre, 384, sha, file)


def _import_module_attr(name: str) -> Callable[[], nn.Module]:
    target = name.removeprefix(MODULE_PREFIX)
    module_path, sep, attr = target.partition(":")
    if not sep or not module_path or not attr:
        raise ForkError(f"custom encoder must be named 'module:<import.path>:<attr>', got {name!r}")
    try:
        obj = importlib.import_module(module_path)
        for part in attr.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as err:
        raise ForkError(f"cannot import custom encoder {target!r}: {err}") from None
    if isinstance(obj, nn.Module):
        return lambda: obj
    if callable(obj):
        def build():
            made = obj()
            if not isinstance(made, nn.Module):
                raise ForkError(f"{target} returned a {type(made).__name__}, expected an nn.Module")
            return made
        return build
    raise ForkError(f"{target} is neither an nn.Module nor a callable returning one")


def _build_custom(name: str, opt: BuildOptions) -> tuple[nn.Module, EncoderSpec]:
    build = _import_module_attr(name)

    def load(module, path):
        state = load_state_dict_file(path)
        state = state.get("state_dict", state) if isinstance(state.get("state_dict"), dict) else state
        load_into(module, state, path, name)

    where = f"custom encoder {name!r} needs its checkpoint:"
    module, sha, file = _weights_or_random(name, opt, build, None, None, load, where)
    pre = Preprocessing(resize=_square(opt.image_size, 224), crop=None, mean=IMAGENET_MEAN, std=IMAGENET_STD)
    with torch.inference_mode():
        probe = module.eval()(torch.zeros(1, 3, *pre.resize))
    return module, EncoderSpec(name, pre, int(probe.flatten(1).shape[1]), sha, file)


ENCODERS: dict[str, EncoderEntry] = {
    "random_conv": EncoderEntry(_build_random_conv, "seeded random frozen conv net, 64x64 input, 512-d; offline"),
    "resnet18": EncoderEntry(_build_resnet, "torchvision ResNet-18, ImageNet weights, 224x224, 512-d"),
    "resnet34": EncoderEntry(_build_resnet, "torchvision ResNet-34, ImageNet weights, 224x224, 512-d"),
    "dinov2_vits14": EncoderEntry(_build_dinov2, "DINOv2 ViT-S/14 CLS token, 224x224, 384-d (timm or hub dir)"),
    "r3m_resnet18": EncoderEntry(_build_r3m, "R3M ResNet-18, resize 256 + center crop 224, 512-d"),
}


def list_encoders() -> dict[str, str]:
    """Registered names and one line each; plus any 'module:<import.path>:<attr>', and '<name>@<side>'."""
    return {name: entry.doc for name, entry in ENCODERS.items()}


def split_image_size(name: str, image_size: int | None = None) -> tuple[str, int | None]:
    """"resnet18@84" -> ("resnet18", 84): a CLI-friendly way to set the network input side.

    >>> split_image_size("resnet18@84"), split_image_size("random_conv")
    (('resnet18', 84), ('random_conv', None))
    """
    base, sep, size = name.rpartition("@")
    if not sep or not size.isdigit():
        return name, image_size
    if image_size is not None and int(image_size) != int(size):
        raise ForkError(f"encoder {name!r} names input side {size} but image_size={image_size} was passed")
    return base, int(size)


def get_encoder(name: str, *, weights: str | Path | None = None, device: str = "cpu", seed: int = 0,
                image_size: int | None = None, download: bool = False, random_init: bool = False) -> FrozenEncoder:
    """A frozen encoder by name; "<name>@<side>" sets the square network input side (e.g. "resnet18@84").

    weights: a local checkpoint file (else the encoder's default file under $TORCH_HOME/hub/checkpoints).
    seed: initialises "random_conv" (and any random_init encoder).
    image_size: square network input side, overriding the encoder's default (e.g. 84 for ResNet at 84x84).
    download: allow torch.hub to fetch known public weights into $TORCH_HOME (off by default).
    random_init: build the architecture with seeded random weights instead of loading any (throughput
        benchmarks only: the latents carry no pretrained meaning).
    """
    name, image_size = split_image_size(name, image_size)
    if name.startswith(MODULE_PREFIX):
        entry = EncoderEntry(_build_custom, "custom")
    else:
        try:
            entry = ENCODERS[name]
        except KeyError:
            known = ", ".join(ENCODERS)
            raise ForkError(f"unknown encoder {name!r}; known: {known}, or 'module:<import.path>:<attr>'") from None
    module, spec = entry.build(name, BuildOptions(weights, seed, image_size, download, random_init))
    return FrozenEncoder(module, spec, device)

