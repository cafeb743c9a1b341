"""Warnings for values that load but look wrong: float features stored in a narrow dtype (bool, uint8, float16,
integers) and cast without a word, and finite values far beyond what a low-dim robot feature holds (flipped
bytes give 1e30 as easily as NaN). Each warning is one line naming the file, episode and key; a `Warnings`
collector keeps one line per (key, kind) with the first episode and a count, so a file with 200 demos stored
as float16 says it once.

>>> w = Warnings()
>>> w.check("f.hdf5", "demo_0", "actions", np.array([[0.5, 2e4]], np.float16))
>>> w.lines()
['file f.hdf5, episode demo_0, key actions: float feature stored as float16, cast to float32', 'file f.hdf5, episode demo_0, key actions: 1 value(s) beyond +-1000 (max |x| 2e+04, first at frame 0); flipped bytes or wrong units?']
"""

from __future__ import annotations

import numpy as np

PLAUSIBLE_ABS = 1e3  # |x| above this in a low-dim state, action or reward is reported (meters, radians, unit commands)
WIDE_FLOATS = ("float32", "float64")


class Warnings:
    """One line per (file, key, kind), in first-seen order; the count of episodes says how often it recurred."""

    def __init__(self, plausible_abs: float = PLAUSIBLE_ABS):
        self.plausible_abs = float(plausible_abs)
        self._seen: dict[tuple, list] = {}

    def add(self, kind: str, message: str, *, file=None, episode=None, key=None) -> None:
        slot = (str(file), key, kind)
        if slot in self._seen:
            self._seen[slot][1] += 1
        else:
            where = ", ".join(f"{n} {v}" for n, v in (("file", file), ("episode", episode), ("key", key))
                              if v is not None)
            self._seen[slot] = [f"{where}: {message}" if where else message, 1]

    def check(self, file, episode, key, values: np.ndarray, *, cast_to: str = "float32") -> None:
        """Warn about the stored dtype of a float feature and values beyond the plausible range."""
        values = np.asarray(values)
        if values.dtype.name not in WIDE_FLOATS:
            self.add("dtype", f"float feature stored as {values.dtype.name}, cast to {cast_to}",
                     file=file, episode=episode, key=key)
        if values.dtype.kind not in "biuf" or values.size == 0:
            return
        with np.errstate(invalid="ignore", over="ignore"):
            big = np.abs(values.astype(np.float64, copy=False)) > self.plausible_abs
        if big.any():
            first = int(np.argwhere(big)[0][0])
            top = float(np.nanmax(np.abs(values[big].astype(np.float64))))
            self.add("range", f"{int(big.sum())} value(s) beyond +-{self.plausible_abs:g} (max |x| {top:.3g}, "
                     f"first at frame {first}); flipped bytes or wrong units?", file=file, episode=episode, key=key)

    def merge(self, other: Warnings) -> Warnings:
        """Add what `other` collected after this one's (as if one collector had seen both, in that order)."""
        for slot, (line, n) in other._seen.items():
            if slot in self._seen:
                self._seen[slot][1] += n
            else:
                self._seen[slot] = [line, n]
        return self

    def lines(self) -> list[str]:
        return [line if n == 1 else f"{line} (and {n - 1} more episode(s))" for line, n in self._seen.values()]

    def __len__(self) -> int:
        return len(self._seen)
