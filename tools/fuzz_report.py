"""Outcome counts of the fuzz corpora of ``tests/test_fuzz.py``, run with the test's examples or more.

    python tools/fuzz_report.py [--scale 1] [--only CORPUS ...] [--json PATH]

Prints one table: per corpus (``tests/test_fuzz.CORPORA``: configurations, actions, policy and scenario
specs, run folders, resume and locks, sweeps, model callables), how many cases were tried and how many
ended ``ok`` (correct behaviour), ``clean_error`` (a named error), ``bad_crash``, ``unnamed_error``,
``silent_accept``, ``silent_nan`` and ``hang`` (see the test module's docstring), then the first finding
of each bad category and the seconds each corpus took. ``--scale`` multiplies the test's example counts
(the same derandomized cases first, then more); ``--json`` also writes the counts there.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from collections import Counter
from pathlib import Path

from hypothesis import given, settings

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]  # this checkout's package, not an installed one
import test_fuzz as fz  # noqa: E402

GOOD = ("ok", "clean_error")


def run_corpus(name: str, examples: int, first: dict[tuple[str, str], str]) -> Counter:
    """The outcome counts of ``examples`` cases of corpus ``name`` (``first``: the first bad finding of each
    category, filled in)."""
    strategy, classify, _ = fz.CORPORA[name]
    counts: Counter = Counter()

    @settings(max_examples=examples, **fz.SETTINGS)
    @given(case=strategy())
    def corpus(case):
        category, detail = classify(*case)
        counts["tried"] += 1
        counts[category] += 1
        if category not in GOOD:
            first.setdefault((name, category), f"{detail} <- {case!r}"[:400])

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        corpus()
    return counts


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=float, default=1.0, help="examples per corpus: the test's times this")
    parser.add_argument("--only", nargs="+", choices=list(fz.CORPORA), help="run only these corpora")
    parser.add_argument("--json", help="also write the counts to this JSON file")
    args = parser.parse_args()
    first: dict[tuple[str, str], str] = {}
    table: dict[str, dict[str, float]] = {}
    for name, (_, _, examples) in fz.CORPORA.items():
        if args.only and name not in args.only:
            continue
        t0 = time.perf_counter()
        counts = run_corpus(name, max(1, round(examples * args.scale)), first)
        table[name] = {
            **{c: counts[c] for c in ("tried", *fz.CATEGORIES)},
            "seconds": round(time.perf_counter() - t0, 1),
        }
    columns = ("tried", *fz.CATEGORIES, "seconds")
    print(f"{'corpus':<18}" + "".join(f"{c:>15}" for c in columns))
    for name, row in table.items():
        print(f"{name:<18}" + "".join(f"{row[c]:>15}" for c in columns))
    total = {c: sum(row[c] for row in table.values()) for c in columns}
    print(f"{'all':<18}" + "".join(f"{round(total[c], 1):>15}" for c in columns))
    for (corpus, category), text in first.items():
        print(f"\nfirst {category} ({corpus}): {text}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"scale": args.scale, "corpora": table, "all": total}, indent=1) + "\n")
    bad = sum(total[c] for c in fz.CATEGORIES if c not in GOOD)
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
