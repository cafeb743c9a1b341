"""README figures cite committed artefacts that hold their numbers (scripts/check_claims.py, issue 18 item 4);
the generated accuracy table matches its records (scripts/fork_accuracy_tables.py --check)."""

import json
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


def _bench_scale():
    import importlib.util

    spec = importlib.util.spec_from_file_location("bench_scale", ROOT / "benchmarks" / "bench_scale.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_scale_benchmark_tables_are_rebuilt_from_their_records():
    bench = _bench_scale()
    for records in sorted((ROOT / "benchmarks" / "results").glob("bench_scale*.jsonl")):
        rows = [json.loads(line) for line in records.read_text().splitlines() if line.strip()]
        name = str(records.relative_to(ROOT))
        assert bench.table(rows, name) + "\n" == records.with_suffix(".md").read_text(), name


def test_a_scale_ratio_compares_the_runs_of_one_command_where_there_are_both():
    bench = _bench_scale()
    rev = {"git_commit": "a" * 40, "dirty": False}

    def run(engine, wall, date, pairs=10):
        return {"pairs": pairs, "engine": engine, "wall_s": wall, "peak_mb": 1.0, "frames_in": 1,
                "code_revision": rev, "boot_id": "b", "date": date}

    # the machine ran at half speed for the second command: its ray run is 4x its own local run
    text = bench.table([run("local", 100, "d1"), run("local", 200, "d2"), run("ray2", 50, "d2"),
                        run("ray2", 30, "d3", pairs=20), run("local", 60, "d1", pairs=20)])
    ray_rows = [line for line in text.splitlines() if "| ray2 |" in line]
    assert "| 4.00x* |" in ray_rows[0]  # not the medians' 150 / 50 = 3.00x
    assert "| 2.00x |" in ray_rows[1]  # no local run in its command: the medians, unmarked
