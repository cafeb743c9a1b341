"""recipes/lowdim_can/report.py and experiments/results_folder.py: committed results folders are what their run
records give, and a hand-edited table is caught."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_fork.experiments.results_folder import BEGIN, END, check_folder, with_section, write_folder

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "recipes" / "lowdim_can" / "results"
FOLDERS = sorted(p for p in RESULTS.iterdir() if (p / "runs").is_dir())


def _report(*args):
    return subprocess.run([sys.executable, str(ROOT / "recipes" / "lowdim_can" / "report.py"), *map(str, args)],
                          check=False, capture_output=True, text=True)


def test_every_committed_folder_matches_its_run_records():
    assert len(FOLDERS) >= 4
    proc = _report("--check", *FOLDERS)
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.parametrize("name, old, new", [
    ("README.md", "| 0.058 |", "| 0.06 |"),  # a p-value in the generated section
    ("results.csv", "1.0549642832306876", "1.06"),  # a CI upper bound
])
def test_check_names_a_hand_edited_number_and_a_rebuild_restores_it(tmp_path, name, old, new):
    folder = tmp_path / "2026-12-15_cpu_small_9k"
    shutil.copytree(RESULTS / folder.name, folder)
    path = folder / name
    committed = path.read_text()
    assert committed.count(old) == 1
    path.write_text(committed.replace(old, new))
    line = committed[:committed.index(old)].count("\n") + 1
    proc = _report("--check", folder)
    assert proc.returncode == 1
    assert f"{path}:{line}: committed" in proc.stdout and new in proc.stdout
    assert _report(folder).returncode == 0
    assert path.read_text() == committed and check_folder(folder) == []


def test_readme_text_outside_the_generated_section_is_free(tmp_path):
    folder = tmp_path / "2026-12-15_cpu_small_15k"  # the section names the folder
    shutil.copytree(RESULTS / folder.name, folder)
    readme = folder / "README.md"
    readme.write_text(readme.read_text().replace("Only the five", "Only  the five"))
    assert check_folder(folder) == []


def test_a_readme_without_the_section_gets_it_appended(tmp_path):
    assert with_section("# title\n", "S") == "# title\n\nS\n"
    assert with_section(f"a\n{BEGIN}\nold\n{END}\nb\n", f"{BEGIN}\nnew\n{END}") == f"a\n{BEGIN}\nnew\n{END}\nb\n"
    folder = tmp_path / "2026-12-15_cpu_small_15k"
    shutil.copytree(RESULTS / folder.name, folder)
    (folder / "README.md").write_text("# only a title\n")
    assert check_folder(folder) == [f"{folder / 'README.md'}: no generated section (run report.py without --check)"]
    write_folder(folder)
    assert check_folder(folder) == [] and BEGIN in (folder / "README.md").read_text()
