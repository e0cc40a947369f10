"""A benchmark folder's files made again from what it holds, without evaluating its rows again.

    python tools/benchmark_files.py --replot DIR [DIR ...]        # the figures and summary.md, from summary.json
    python tools/benchmark_files.py --reaggregate DIR [DIR ...]   # the statistics, from episodes.csv (then --replot)
    python tools/benchmark_files.py --validation DIR [DIR ...]    # validation.csv (simulates the scripted rows)

Each is a function of :mod:`baselines.harness.benchmark` (:func:`~baselines.harness.benchmark.replot`,
:func:`~baselines.harness.benchmark.reaggregate`, :func:`~baselines.harness.benchmark.write_validation`).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from baselines.harness.benchmark import reaggregate, replot, write_validation


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python tools/benchmark_files.py", description=__doc__.split("\n\n")[0])
    what = ap.add_mutually_exclusive_group(required=True)
    what.add_argument("--replot", nargs="+", metavar="DIR", help="benchmark folders (summary.json)")
    what.add_argument("--reaggregate", nargs="+", metavar="DIR", help="benchmark folders (summary.json, episodes.csv)")
    what.add_argument("--validation", nargs="+", metavar="DIR", help="write validation.csv (scripted rows, simulated)")
    ap.add_argument("--allow-pickle", action="store_true", help="let old runs' pickled statistics load (trusted)")
    args = ap.parse_args(argv)
    for folder in args.validation or ():
        print(f"{folder}: wrote {write_validation(folder)}", flush=True)
    for folder in args.reaggregate or ():
        result = reaggregate(folder)
        print(f"{folder}: wrote {', '.join(str(f) for f in result.files)}")
    for folder in args.replot or ():
        result = replot(folder, allow_pickle=args.allow_pickle)
        print(f"{folder}: wrote {', '.join(str(f) for f in result.files)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
