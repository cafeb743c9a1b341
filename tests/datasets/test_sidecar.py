import json

import pytest

from lerobot_fork.datasets.sidecar import (
    SIDECAR_FORMAT,
    SIDECAR_PATH,
    episode_table,
    file_sha256,
    read_sidecar,
    write_sidecar,
)
from lerobot_fork.errors import ForkError


def make_sidecar(episodes: int = 2) -> dict:
    return {
        "format": SIDECAR_FORMAT,
        "source": {
            "file": "/data/can.hdf5",
            "sha256": "ab" * 32,
            "env_args": {"env_name": "PickPlaceCan"},
            "adapter": "robomimic_can_paired",
        },
        "episodes": [
            {
                "episode_index": i,
                "source_demo": f"demo_{i}",
                "success": i % 2 == 0,
                "return": 1.0 if i % 2 == 0 else 0.0,
                "masks": ["train"],
                "init_state": [0.0, 1.5, -2.0],
                "model_file": "<mujoco/>",
                "pair_id": i // 2,
                "role": "success" if i % 2 == 0 else "failure",
                "true_fork": None if i % 2 == 0 else 12,
                "failure_mode": None,
            }
            for i in range(episodes)
        ],
    }


def test_round_trip(tmp_path):
    sidecar = make_sidecar(3)
    path = write_sidecar(tmp_path, sidecar)
    assert path == tmp_path / SIDECAR_PATH
    assert read_sidecar(tmp_path) == sidecar
    assert [e["source_demo"] for e in episode_table(tmp_path)] == ["demo_0", "demo_1", "demo_2"]
    assert not list(path.parent.glob("*.partial"))


def test_command_fork_is_optional(tmp_path):
    sidecar = make_sidecar(2)  # written before generator version 2: no command_fork
    write_sidecar(tmp_path, sidecar)
    sidecar["episodes"][1]["command_fork"] = 15
    write_sidecar(tmp_path, sidecar)
    assert read_sidecar(tmp_path)["episodes"][1]["command_fork"] == 15


def test_missing_sidecar_names_the_file(tmp_path):
    with pytest.raises(ForkError, match="no lerobot-fork sidecar") as err:
        read_sidecar(tmp_path)
    assert err.value.file == tmp_path / SIDECAR_PATH


def test_unreadable_sidecar(tmp_path):
    (tmp_path / "meta").mkdir()
    (tmp_path / SIDECAR_PATH).write_text("{")
    with pytest.raises(ForkError, match="cannot read sidecar"):
        read_sidecar(tmp_path)


@pytest.mark.parametrize(
    ("change", "episode", "key"),
    [
        (lambda s: s.update(format="x"), None, "format"),
        (lambda s: s["source"].pop("sha256"), None, "source.sha256"),
        (lambda s: s.update(episodes=[]), None, "episodes"),
        (lambda s: s["episodes"][1].pop("success"), 1, "success"),
        (lambda s: s["episodes"][1].update(success=1), 1, "success"),
        (lambda s: s["episodes"][1].update(pair_id=True), 1, "pair_id"),
        (lambda s: s["episodes"][1].update(episode_index=5), 1, "episode_index"),
        (lambda s: s["episodes"][1].update(role="winner"), 1, "role"),
        (lambda s: s["episodes"][1].update(init_state=[1.0, float("nan")]), 1, "init_state"),
        (lambda s: s["episodes"][0].update(masks=[1]), 0, "masks"),
        (lambda s: s["episodes"][1].update(command_fork="14"), 1, "command_fork"),
    ],
)
def test_bad_sidecar_is_refused_on_write_and_read(tmp_path, change, episode, key):
    sidecar = make_sidecar(2)
    change(sidecar)
    with pytest.raises(ForkError) as err:
        write_sidecar(tmp_path, sidecar)
    assert (err.value.episode, err.value.key) == (episode, key)
    (tmp_path / "meta").mkdir(exist_ok=True)
    (tmp_path / SIDECAR_PATH).write_text(json.dumps(sidecar))
    with pytest.raises(ForkError) as err:
        read_sidecar(tmp_path)
    assert (err.value.file, err.value.key) == (tmp_path / SIDECAR_PATH, key)


def test_file_sha256(tmp_path):
    path = tmp_path / "blob"
    path.write_bytes(b"abc")
    assert (
        file_sha256(path, chunk_bytes=2) == "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    )


def test_package_exports_resolve():
    import lerobot_fork.datasets as package

    for name in package.__all__:
        assert getattr(package, name) is not None
    with pytest.raises(AttributeError):
        package.no_such_name  # noqa: B018
