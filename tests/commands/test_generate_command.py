"""`lerobot-fork generate can-paired`: argument handling (the simulation itself is tested in tests/sim)."""

import pytest

from lerobot_fork.cli import build_parser, main


def test_parses_the_issue_command_line(tmp_path):
    args = build_parser().parse_args(
        ["generate", "can-paired", "--pairs", "3", "--seed", "5", "--out", str(tmp_path / "x.hdf5"),
         "--workers", "2", "--failure-modes", "toss,drop,wrong_bin,miss", "--images"]
    )  # fmt: skip
    assert (args.pairs, args.seed, args.workers, args.images) == (3, 5, 2, True)
    assert args.failure_modes == ("toss", "drop", "wrong_bin", "miss")
    defaults = build_parser().parse_args(["generate", "can-paired", "--pairs", "1", "--seed", "0", "--out", "y"])
    assert defaults.failure_modes == ("toss",) and defaults.workers is None and not defaults.images


def test_unknown_failure_modes_are_an_argparse_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["generate", "can-paired", "--pairs", "1", "--seed", "0", "--out", str(tmp_path / "x"),
              "--failure-modes", "toss,fling"])  # fmt: skip
    assert exit_info.value.code == 2 and "fling" in capsys.readouterr().err


def test_an_existing_output_exits_2_and_is_kept(tmp_path, capsys):
    out = tmp_path / "x.hdf5"
    out.write_bytes(b"keep")
    assert main(["generate", "can-paired", "--pairs", "1", "--seed", "0", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err and out.read_bytes() == b"keep"
