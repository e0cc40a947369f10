"""Outcome counts of the fuzz corpora of ``tests/test_fuzz.py``, with more examples than the test runs.

    python benchmarks/fuzz_report.py [--configs 5000] [--actions 2500]

Prints one table: per corpus, how many cases were tried and how many ended ``ok`` (a valid env or step
that behaved), ``clean_error`` (a ValueError / TypeError naming the culprit), ``bad_crash``,
``silent_accept``, ``silent_nan`` and ``hang`` (see the test module's docstring), then the first
finding of each bad category.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections import Counter
from pathlib import Path

from hypothesis import given, settings

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]  # this checkout's package, not an installed one
import test_fuzz as fz  # noqa: E402


def run(configs: int, actions: int) -> dict[str, Counter]:
    counts = {"configurations": Counter(), "actions": Counter()}
    first: dict[tuple[str, str], str] = {}

    def record(corpus: str, category: str, detail: str, case: object) -> None:
        counts[corpus]["tried"] += 1
        counts[corpus][category] += 1
        if category not in ("ok", "clean_error"):
            first.setdefault((corpus, category), f"{detail} <- {case!r}"[:400])

    @settings(max_examples=configs, **fz.SETTINGS)
    @given(case=fz.config_cases())
    def config_corpus(case):
        record("configurations", *fz.classify_config(*case), case)

    @settings(max_examples=actions, **fz.SETTINGS)
    @given(case=fz.action_cases())
    def action_corpus(case):
        record("actions", *fz.classify_actions(*case), case)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        config_corpus()
        action_corpus()
    columns = ("tried",) + fz.CATEGORIES
    print(f"{'corpus':<16}" + "".join(f"{c:>15}" for c in columns))
    for corpus, c in counts.items():
        print(f"{corpus:<16}" + "".join(f"{c[col]:>15}" for col in columns))
    for (corpus, category), text in first.items():
        print(f"\nfirst {category} ({corpus}): {text}")
    return counts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", type=int, default=5000)
    parser.add_argument("--actions", type=int, default=2500)
    args = parser.parse_args()
    t0 = time.perf_counter()
    run(args.configs, args.actions)
    print(f"\n{time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
