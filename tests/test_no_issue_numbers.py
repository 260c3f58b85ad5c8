"""No tracker references ("issue" followed by a number) in the code, its docstrings or comments:
the code says what it does and why, the history lives in git."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("tissuestress", "plugins", "tests", "benchmarks", "scripts")
PATTERN = re.compile(r"\bissues?\s*#?\s*\d+", re.IGNORECASE)


def test_pattern_finds_the_forms_it_should():
    word = "issue"  # split so that this file does not match itself
    for text in (f"({word} 12)", f"{word.title()} 5, last item", f"{word}s 13 and 16",
                 f"{word} #9"):
        assert PATTERN.search(text), text
    assert not PATTERN.search("a known issue with 3 frames") and not PATTERN.search("tissue 4")


def test_no_issue_number_in_the_code():
    hits = []
    for folder in FOLDERS:
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix not in (".py", ".yaml", ".toml") or "__pycache__" in path.parts:
                continue
            for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                if PATTERN.search(line):
                    hits.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not hits, "\n".join(hits)
