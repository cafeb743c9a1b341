"""Data shipped with the package."""

from pathlib import Path

HERE = Path(__file__).parent
# 12 generated PickPlaceCan pairs (robosuite 1.5.1, scripted expert; RoboMimic low-dim layout with the true
# fork of every failure): `lerobot-fork generate can-paired --pairs 12 --seed 7 ...` (see README).
CAN_PAIRED_SAMPLE = HERE / "can_paired_sample.hdf5"
