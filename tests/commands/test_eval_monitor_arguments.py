"""`lerobot-fork eval --monitor.X=V` becomes the env config's `--env.monitor_X=V`; the traces default to
OUTPUT_DIR/monitor; an unknown option or one without the library is an error."""

import pytest

from lerobot_fork.commands.eval import monitor_arguments
from lerobot_fork.errors import ForkError


def test_monitor_options_map_to_env_fields():
    args = ["--env.type=robosuite_can", "--monitor.library=LIB", "--output_dir=OUT/", "--monitor.alpha=0.1",
            "--monitor.stop_on_alarm=true"]
    assert monitor_arguments(args) == ["--env.type=robosuite_can", "--output_dir=OUT/", "--env.monitor_library=LIB",
                                       "--env.monitor_alpha=0.1", "--env.monitor_stop_on_alarm=true",
                                       "--env.monitor_record_dir=OUT/monitor"]
    assert monitor_arguments(["--seed=1"]) == ["--seed=1"]  # no monitor: untouched


@pytest.mark.parametrize("args, message", [(["--monitor.alpah=0.1", "--monitor.library=L"], "unknown"),
                                           (["--monitor.library"], "valueless"),
                                           (["--monitor.alpha=0.1"], "need --monitor.library")])
def test_bad_monitor_options_are_errors(args, message):
    with pytest.raises(ForkError, match=message):
        monitor_arguments(args)
