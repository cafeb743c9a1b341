"""Runtime fork monitor (issue 15): the numeric part is `lerobot_fork.core.monitor` (pure numpy/numba); the
library's I/O is `library_io`. Use in any control loop:

    >>> from lerobot_fork.monitor import Monitor, load_library
    >>> monitor = Monitor(load_library("LIB"))  # doctest: +SKIP
    >>> monitor.reset(obs0)  # doctest: +SKIP
    >>> score, alarm = monitor.step(obs, action)  # each step, before the action is executed  # doctest: +SKIP
"""

from lerobot_fork.core.monitor import (
    Library,
    Monitor,
    MonitorConfig,
    build_library,
    calibrate_threshold,
    conformal_threshold,
    episode_scores,
)
from lerobot_fork.monitor.library_io import library_from_dataset, load_library, save_library

__all__ = ["Library", "Monitor", "MonitorConfig", "build_library", "calibrate_threshold", "conformal_threshold",
           "episode_scores", "library_from_dataset", "load_library", "save_library"]
