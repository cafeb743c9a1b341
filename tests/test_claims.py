"""README figures cite committed artefacts that hold their numbers (scripts/check_claims.py, issue 18 item 4);
the generated accuracy table matches its records (scripts/fork_accuracy_tables.py --check)."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

import check_claims


def test_every_readme_figure_is_in_the_artefact_it_cites():
    assert check_claims.check(ROOT / "README.md") == []


def test_a_typed_number_that_its_artefact_lacks_fails(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("## Measured here\n\n| what | figure |\n|---|---|\n"
                      "| auto, seed 2 (`docs/results/acc_auto.md`) | within 8 0.95 |\n"
                      "| auto, seed 2 (`docs/results/acc_auto.md`) | within 8 12.345 |\n"
                      "| speed | 5 pairs/s |\n")
    problems = check_claims.check(readme)
    assert len(problems) == 2 and "'12.345'" in problems[0] and "cites no committed artefact" in problems[1]


def test_the_accuracy_table_is_rebuilt_from_its_records():
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "fork_accuracy_tables.py"), "--check"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_the_sweep_timings_table_is_rebuilt_from_the_run_records():
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "sweep_timings.py"), "--check",
                           str(ROOT / "docs" / "results" / "sweep_timings.md")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
