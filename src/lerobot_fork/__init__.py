"""lerobot-fork: CoP-Miner fork mining and fork-aware curation for LeRobot datasets."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("lerobot-fork")
except PackageNotFoundError:  # running from a source tree without install
    __version__ = "0.0.0+src"
