"""Every user error of `lerobot-fork curate` / `evaluate-forks` ends in one line `lerobot-fork <cmd>: error: ...`
naming the culprit, exit code 2, and nothing left behind (no output, no hidden staging folder)."""

import errno
import json
import shutil
import subprocess
import sys
import tempfile
import textwrap

import h5py
import pytest

from lerobot_fork.cli import main as cli_main


def _curate_args(root, out, repo="local/planted", *extra):
    return ["curate", "--repo-id", repo, "--root", str(root), "--output-repo-id", "local/o", "--output-root", str(out),
            "--no-report", *extra]


def _error_line(capsys, command="curate") -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith(f"lerobot-fork {command}: error:")]
    assert len(lines) == 1, err
    return lines[0]


def _nothing_left(out) -> bool:
    return not out.exists() and not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.partial")]


@pytest.mark.parametrize("rule", ["late+-5", "late+-100", "late+abc", "late+", "late+1.5", "late+" + "9" * 25,
                                  "late+²", "bc_everything"])
def test_bad_rule_is_refused_at_parse_time(tmp_path, capsys, rule):
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_:
        cli_main(_curate_args(tmp_path / "no_such_dataset", out, "local/x", "--rule", rule))
    assert exit_.value.code == 2
    line = _error_line(capsys)
    assert "argument --rule" in line and repr(rule) in line  # refused before the (missing) dataset is looked at
    assert "no_such_dataset" not in line and not out.exists()


def test_edited_source_hdf5_is_refused_unless_asked(planted_dataset, tmp_path, capsys):
    hdf5, root, repo = planted_dataset(3)
    with h5py.File(hdf5, "r+") as f:
        f["data/demo_1/actions"][3, 0] += 0.5
    out = tmp_path / "out"
    assert cli_main(_curate_args(root, out, repo, "--format", "robomimic")) == 2
    line = _error_line(capsys)
    assert str(hdf5) in line and "sha256" in line and "--no-source-check" in line
    assert _nothing_left(out)

    assert cli_main(_curate_args(root, out, repo, "--format", "robomimic", "--no-source-check")) == 0
    err = capsys.readouterr().err
    assert f"warning: file {hdf5}: not checked against the sha256" in err
    record = json.loads((out / "meta" / "lerobot_fork_curation.json").read_text())
    assert any("--no-source-check" in w for w in record["warnings"])
    with h5py.File(out / "robomimic" / "curated.hdf5") as f:
        assert "cop_prefix" in f["mask"]


IO_FAILURES = {  # errno, where it strikes, words of the hint
    "disk full while writing data": (errno.ENOSPC, "write", "disk is full"),
    "quota exceeded": (errno.EDQUOT, "write", "quota"),
    "read-only file system": (errno.EROFS, "mkdtemp", "read-only"),
    "no permission on the output folder": (errno.EACCES, "mkdtemp", "permission"),
    "immutable output folder": (errno.EPERM, "mkdtemp", "immutable"),
}


@pytest.mark.parametrize("case", list(IO_FAILURES))
def test_io_failure_is_one_line_naming_the_path(planted_dataset, tmp_path, capsys, monkeypatch, case):
    import pyarrow.parquet as pq

    code, where, hint = IO_FAILURES[case]
    _, root, repo = planted_dataset(3)
    out = tmp_path / "out"

    def fail(path):
        def raise_(*args, **kwargs):
            raise OSError(code, f"{errno.errorcode[code]} (simulated)", str(path))
        return raise_

    if where == "write":  # the data parquet of the staged dataset
        monkeypatch.setattr(pq.ParquetWriter, "write_table", fail(out.parent / "data.parquet"))
    else:
        monkeypatch.setattr(tempfile, "mkdtemp", fail(out.parent))
    assert cli_main(_curate_args(root, out, repo)) == 2
    line = _error_line(capsys)
    assert str(out.parent) in line and hint in line and errno.errorcode[code] in line, line
    assert _nothing_left(out)


def test_output_below_a_file_and_evaluate_forks_out_a_file(planted_dataset, tmp_path, capsys):
    _, root, repo = planted_dataset(3)
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    assert cli_main(_curate_args(root, blocker / "out", repo)) == 2
    line = _error_line(capsys)
    assert str(blocker) in line and "a file is in the way" in line
    assert blocker.read_text() == "not a folder"

    code = cli_main(["evaluate-forks", "--repo-id", repo, "--root", str(root), "--align", "time",
                     "--out", str(blocker)])
    assert code == 2
    line = _error_line(capsys, "evaluate-forks")
    assert str(blocker) in line and "a file is in the way" in line
    assert blocker.read_text() == "not a folder"


def test_immutable_output_folder_for_real(planted_dataset, tmp_path, capsys):
    _, root, repo = planted_dataset(3)
    parent = tmp_path / "locked"
    parent.mkdir()
    if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(parent)], check=False).returncode != 0:
        pytest.skip("chattr +i is not available here (needs root on ext4/xfs)")
    try:
        if (parent / "probe").exists() or _can_create(parent):
            pytest.skip("chattr +i did not make the folder immutable")
        assert cli_main(_curate_args(root, parent / "out", repo)) == 2
        line = _error_line(capsys)
        assert f"file {parent}: Operation not permitted" in line and "immutable" in line
    finally:
        subprocess.run(["chattr", "-i", str(parent)], check=True)
    assert list(parent.iterdir()) == []


def _can_create(folder) -> bool:
    try:
        (folder / "probe").mkdir()
    except OSError:
        return False
    (folder / "probe").rmdir()
    return True


def test_disk_full_and_read_only_file_system_for_real(planted_dataset, tmp_path):
    """Real ENOSPC and EROFS: two small tmpfs mounts in a private mount namespace (unshare, no root needed)."""
    if shutil.which("unshare") is None or subprocess.run(["unshare", "-rm", "true"], check=False).returncode != 0:
        pytest.skip("unshare -rm (user and mount namespaces) is not available here")
    _, root, repo = planted_dataset(3)
    full, readonly = tmp_path / "full", tmp_path / "readonly"
    full.mkdir(), readonly.mkdir()
    script = textwrap.dedent(f"""
        import json, subprocess, sys
        from lerobot_fork.cli import main
        out = {{}}
        for name, folder in (("full", {str(full)!r}), ("readonly", {str(readonly)!r})):
            code = main({["curate", "--repo-id", repo, "--root", str(root), "--output-repo-id", "local/o",
                          "--no-report"]!r} + ["--output-root", folder + "/out"])
            out[name] = [code, sorted(__import__("os").listdir(folder))]
        print("RESULT " + json.dumps(out))
    """)
    mount = (f"mount -t tmpfs -o size=48k tmpfs {full} && mount -t tmpfs -o size=1m,ro tmpfs {readonly} && "
             f"exec {sys.executable} -c \"$0\"")
    run = subprocess.run(["unshare", "-rm", "sh", "-c", mount, script], capture_output=True, text=True,
                         timeout=300, check=False)
    result = json.loads(next(line for line in run.stdout.splitlines() if line.startswith("RESULT "))[7:])
    errors = [line for line in run.stderr.splitlines() if line.startswith("lerobot-fork curate: error:")]
    assert result == {"full": [2, []], "readonly": [2, []]}, run.stderr[-3000:]
    assert len(errors) == 2, run.stderr[-3000:]
    assert str(full) in errors[0] and "disk is full" in errors[0]
    assert f"file {readonly}: Read-only file system" in errors[1] and "choose an output folder" in errors[1]


def test_dtype_casts_and_implausible_values_are_warned_from_convert_to_the_report(tmp_path, capsys):
    import numpy as np

    from lerobot_fork.testing import write_planted_hdf5

    hdf5 = write_planted_hdf5(tmp_path / "narrow.hdf5", 3)
    with h5py.File(hdf5, "r+") as f:
        for name in f["data"]:
            obs = f[f"data/{name}/obs"]
            narrow = obs["robot0_gripper_qpos"][:].astype(np.float16)
            del obs["robot0_gripper_qpos"]
            obs["robot0_gripper_qpos"] = narrow
        f["data/demo_3/obs/object"][10, 2] = 5.0e4  # flipped bytes: finite, absurd
    root, out = tmp_path / "lerobot", tmp_path / "curated"
    assert cli_main(["convert", "robomimic", "--hdf5", str(hdf5), "--repo-id", "local/n", "--root", str(root),
                     "--min-length", "15"]) == 0
    err = capsys.readouterr().err
    warned = [line for line in err.splitlines() if line.startswith("warning: ")]
    assert len(warned) == 2, err
    assert "key obs/robot0_gripper_qpos: float feature stored as float16" in warned[0]
    assert "episode demo_3, key obs/object: 1 value(s) beyond +-1000" in warned[1] and str(hdf5) in warned[1]
    sidecar = json.loads((root / "meta" / "lerobot_fork.json").read_text())
    assert sidecar["warnings"] == [w.removeprefix("warning: ") for w in warned]

    assert cli_main(["curate", "--repo-id", "local/n", "--root", str(root), "--output-repo-id", "local/o",
                     "--output-root", str(out)]) == 0
    err = capsys.readouterr().err
    record = json.loads((out / "meta" / "lerobot_fork_curation.json").read_text())
    assert record["warnings"][:2] == sidecar["warnings"]
    assert any("key observation.environment_state" in w and "beyond +-1000" in w for w in record["warnings"])
    assert all(f"warning: {w}" in err for w in record["warnings"])
    assert "## Warnings" in (out / "report" / "summary.md").read_text()


@pytest.mark.parametrize("field, value", [("true_fork", -5), ("true_fork", 10_000), ("command_fork", -2),
                                          ("pair_id", -1)])
def test_ground_truth_outside_the_episode_in_a_sidecar_is_an_error(planted_dataset, tmp_path, capsys, field, value):
    _, root, repo = planted_dataset(3)
    path = root / "meta" / "lerobot_fork.json"
    sidecar = json.loads(path.read_text())
    sidecar["episodes"][3][field] = value
    path.write_text(json.dumps(sidecar))
    out = tmp_path / "out"
    assert cli_main(_curate_args(root, out, repo)) == 2
    line = _error_line(capsys)
    assert f"file {path}, episode 3, key {field}:" in line and str(value) in line
    assert _nothing_left(out)
