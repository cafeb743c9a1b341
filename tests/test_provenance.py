import json
import subprocess
import sys

from lerobot_fork.provenance import code_changed, code_revision, environment, source_sha256


def test_code_revision_names_the_checkout_and_the_source():
    rev = code_revision()
    assert set(rev) == {"git_commit", "dirty", "package_version", "source_sha256"}
    assert rev["source_sha256"] == source_sha256() and len(rev["source_sha256"]) == 64
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True)
    if head.returncode == 0:  # tests run from a checkout: the commit is the checkout's
        assert rev["git_commit"] == head.stdout.strip() and isinstance(rev["dirty"], bool)


def test_a_changed_results_file_is_not_a_change_of_code(tmp_path):
    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    for rel in ("src/pkg/a.py", "benchmarks/results/b.jsonl", "recipes/r/results/x/run.json", "README.md"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("1\n")
    git("init", "-q")
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "x")
    assert code_changed(tmp_path) is False
    (tmp_path / "benchmarks/results/b.jsonl").write_text("1\n2\n")  # a record appended
    (tmp_path / "recipes/r/results/x/new.json").write_text("{}")  # a new record
    (tmp_path / "README.md").write_text("2\n")  # not a code path
    assert code_changed(tmp_path) is False
    (tmp_path / "recipes/r/sweep.py").write_text("")  # new code
    assert code_changed(tmp_path) is True
    (tmp_path / "recipes/r/sweep.py").unlink()
    (tmp_path / "src/pkg/a.py").write_text("2\n")
    assert code_changed(tmp_path) is True


def test_evaluate_forks_writes_a_record_of_what_made_its_tables(tmp_path):
    from lerobot_fork.data import CAN_PAIRED_SAMPLE
    from lerobot_fork.datasets.robomimic_convert import convert_robomimic

    convert_robomimic(CAN_PAIRED_SAMPLE, "local/s", tmp_path / "ds")
    out = tmp_path / "acc"
    cmd = [sys.executable, "-m", "lerobot_fork.cli", "evaluate-forks", "--repo-id", "local/s", "--root",
           str(tmp_path / "ds"), "--presets", "auto", "paper", "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, env={"HF_HUB_OFFLINE": "1", "PATH": ""})
    assert done.returncode == 0, done.stderr[-2000:]
    record = json.loads((out / "record.json").read_text())
    assert record["command"][1:3] == ["evaluate-forks", "--repo-id"]
    assert record["code_revision"]["source_sha256"] == source_sha256()
    assert set(record["presets"]) == {"auto", "paper"} and record["presets"]["auto"]["config"]["detector"] == "auto"
    assert len(record["dataset"]["source_sha256"]) == 64
    assert record["calibrations"]["auto"]["null_pairs"] == 12 and "paper" not in record["calibrations"]
    assert record["environment"] == json.loads(json.dumps(environment()))


def test_generated_files_carry_the_code_revision(tmp_path):
    import h5py

    from lerobot_fork.sim.robomimic_file import REVISION_ATTR, write_header

    with h5py.File(tmp_path / "x.hdf5", "w") as f:
        write_header(f, env_args={"env_name": "PickPlaceCan"}, total=0, generator={"seed": 0})
    with h5py.File(tmp_path / "x.hdf5", "r") as f:
        assert json.loads(f["data"].attrs[REVISION_ATTR]) == code_revision()


def test_environment_names_the_packages_that_decide_the_numbers(tmp_path):
    import h5py
    import mujoco
    import numpy

    from lerobot_fork.provenance import ENVIRONMENT_PACKAGES, environment
    from lerobot_fork.sim.robomimic_file import ENVIRONMENT_ATTR, write_header

    env = environment()
    assert set(env["packages"]) == set(ENVIRONMENT_PACKAGES) and env["python"] and env["machine"]
    assert env["packages"]["mujoco"] == mujoco.__version__ and env["packages"]["numpy"] == numpy.__version__
    with h5py.File(tmp_path / "x.hdf5", "w") as f:
        write_header(f, env_args={"env_name": "PickPlaceCan"}, total=0, generator={"seed": 0})
    with h5py.File(tmp_path / "x.hdf5", "r") as f:
        assert json.loads(f["data"].attrs[ENVIRONMENT_ATTR]) == env
