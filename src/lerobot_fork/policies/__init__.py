"""LeRobot policies of lerobot-fork. `lerobot-train --policy.discover_packages_path=lerobot_fork.policies`
imports this package and its subpackages, which registers them (`--policy.type=bc_rnn_gmm`)."""

from . import bc_rnn_gmm

__all__ = ["bc_rnn_gmm"]
