"""A damaged or incomplete input LeRobotDataset is one error line naming the damaged file (not the folder, not an
offline hub lookup)."""

import re
import shutil

import pytest

from lerobot_fork.cli import main as cli_main
from lerobot_fork.testing import write_plain_lerobot_dataset

DATA = "data/chunk-000/file-000.parquet"
EPISODES = "meta/episodes/chunk-000/file-000.parquet"


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    root = tmp_path_factory.mktemp("plain") / "ds"
    write_plain_lerobot_dataset(root, "me/plain", pairs=3)
    return root


def _zero_middle(path):
    blob = bytearray(path.read_bytes())
    blob[len(blob) // 2: len(blob) // 2 + 64] = bytes(64)
    path.write_bytes(bytes(blob))


DAMAGE = {  # what happens -> (file named, words)
    "data parquet deleted": (DATA, lambda p: p.unlink(), "missing"),
    "data parquet corrupt": (DATA, _zero_middle, "damaged parquet"),
    "data parquet truncated": (DATA, lambda p: p.write_bytes(p.read_bytes()[:400]), "damaged parquet"),
    "episodes parquet corrupt": (EPISODES, _zero_middle, "damaged parquet"),
    "episodes parquet deleted": ("meta/episodes", lambda p: (p / "chunk-000" / "file-000.parquet").unlink(),
                                 "no episode metadata"),
    "tasks parquet corrupt": ("meta/tasks.parquet", _zero_middle, "damaged parquet"),
    "info.json not JSON": ("meta/info.json", lambda p: p.write_text("{\"codebase_version\": "), "info.json"),
    "stats.json not JSON": ("meta/stats.json", lambda p: p.write_text("[1,"), "stats.json"),
}


@pytest.mark.parametrize("case", list(DAMAGE))
def test_damaged_dataset_names_the_file(plain, tmp_path, capsys, monkeypatch, case):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    relative, damage, words = DAMAGE[case]
    root = tmp_path / "ds"
    shutil.copytree(plain, root)
    damage(root / relative)
    out = tmp_path / "out"
    code = cli_main(["curate", "--repo-id", "me/plain", "--root", str(root), "--output-repo-id", "me/o",
                     "--output-root", str(out), "--no-report"])
    assert code == 2
    lines = [line for line in capsys.readouterr().err.splitlines() if line.startswith("lerobot-fork curate: error:")]
    # the file, and the episode being read where the damage shows while reading an episode's rows
    named = re.search(rf"file {re.escape(str(root / relative))}(, episode \d+)?:", lines[0]) if lines else None
    assert len(lines) == 1 and named and words in lines[0], lines
    assert "OfflineModeIsEnabled" not in lines[0] and not out.exists()
    assert [p for p in tmp_path.iterdir() if p.name.startswith(".out")] == []


def test_metadata_equals_lerobots_in_one_chunk_per_file(tmp_path):
    """meta.episodes holds lerobot's own values for every column but the per-episode stats, read a file at a time:
    one Arrow chunk per meta/episodes file, not one per row group as `pq.read_table` returns (lerobot writes a
    row group per few episodes; at 200,000 episodes those chunks cost 260 MB)."""
    import pyarrow.parquet as pq
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata

    from lerobot_fork.datasets.source import open_source_metadata

    root = tmp_path / "ds"
    write_plain_lerobot_dataset(root, "me/plain", pairs=12)
    assert pq.ParquetFile(root / EPISODES).num_row_groups > 1  # else one chunk per file proves nothing
    ours = open_source_metadata("me/plain", root, progress=False).meta.episodes
    theirs = LeRobotDatasetMetadata("me/plain", root=root).episodes
    assert ours.column_names == [c for c in theirs.column_names if not c.startswith("stats/")]
    for name in ours.column_names:
        assert ours[name] == theirs[name], name
        assert ours.data.column(name).num_chunks == 1, name
