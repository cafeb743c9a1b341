"""Check that every figure in README.md's "Measured here" table cites a committed artefact and that each number
in it appears in one of the artefacts it cites (issue 18, item 4). Exit 1 listing each row that fails.

    .venv/bin/python scripts/check_claims.py [README.md]

A row cites files by backticked repository paths (`docs/results/acc_auto.md`, `benchmarks/results/x.txt`, a
folder: its *.md, *.txt, *.csv and *.json files). A number is found when the artefact holds it as written
(thousands separators dropped), or, for "N %", as the fraction N/100 with 2 or 3 decimals, anywhere in the cited
files: a loose check (a number that its file lacks is caught; one found in the wrong cell is not). Numbers that are
part of the row's own wording (a count of pairs, seeds, rollouts, a resolution) are checked the same way, so
the artefact must state them too.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## Measured here"
NUMBER = re.compile(r"(?<![\w.])[-+]?\d[\d,]*(?:\.\d+)?(?:\s?%)?")
PATH = re.compile(r"`([\w./\-]+/[\w./\-]*)`")


def rows(readme: Path) -> list[str]:
    text = readme.read_text()
    if SECTION not in text:
        return []
    body = text[text.index(SECTION):].split("\n## ", 1)[0]
    return [line for line in body.splitlines() if line.startswith("|") and not set(line) <= set("|- ")][1:]


def artefact_text(ref: str) -> str | None:
    path = ROOT / ref
    if path.is_file():
        return path.read_text(errors="replace")
    if path.is_dir():
        files = sorted(p for p in path.rglob("*") if p.suffix in (".md", ".txt", ".csv", ".json") and p.is_file())
        return "\n".join(p.read_text(errors="replace") for p in files)
    return None


def forms(token: str) -> list[str]:
    pct = token.endswith("%")
    raw = token.rstrip("%").strip().replace(",", "").lstrip("+")
    out = [raw]
    if pct:
        value = float(raw) / 100
        out += [f"{value:.2f}", f"{value:.3f}", f"{value:.4f}"]
    if "." in raw:  # 0.90 also as 0.9 or 0.900 (tables print 3 decimals)
        out += [raw.rstrip("0").rstrip("."), raw + "0", raw + "00"]
    return out


def found(token: str, text: str) -> bool:
    return any(re.search(rf"(?<![\d.]){re.escape(f)}(?!\d)", text) for f in forms(token))


def check(readme: Path) -> list[str]:
    problems = []
    for line in rows(readme):
        cells = [c.strip() for c in line.strip("|").split("|")]
        refs = PATH.findall(line)
        texts = [t for t in (artefact_text(r) for r in refs) if t is not None]
        if not refs or not texts:
            problems.append(f"cites no committed artefact: {line[:100]}")
            continue
        missing = [r for r in refs if artefact_text(r) is None]
        if missing:
            problems.append(f"cites missing files {missing}: {line[:100]}")
        figure = PATH.sub("", cells[-1])
        for token in NUMBER.findall(figure):
            if not any(found(token, t) for t in texts):
                problems.append(f"{token.strip()!r} not in {refs}: {line[:100]}")
    return problems


def main() -> int:
    readme = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "README.md"
    problems = check(readme)
    for p in problems:
        print(p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
