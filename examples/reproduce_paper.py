"""Reproduce the paper's Section 5 (Simulations): a thin wrapper of ``ptc-env reproduce``.

    python examples/reproduce_paper.py --out results/reproduce            # full run (~10 min on 2 cores)
    python examples/reproduce_paper.py --out /tmp/smoke --quick           # dt = 1e-3, three points per sweep
    python examples/reproduce_paper.py --out results/reproduce --figures-dir docs/figures

See docs/reproduction.md for what each experiment is and how it compares with the paper.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from baselines.harness.reproduce import reproduce


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default="results/reproduce")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--figures-dir", default=None, help="also write the key figures here (docs/figures)")
    p.add_argument("--overwrite", action="store_true", help="replace the results in a non-empty --out")
    args = p.parse_args()
    figures_dir = None if args.figures_dir is None else Path(args.figures_dir)
    reproduce(Path(args.out), quick=args.quick, figures_dir=figures_dir, overwrite=args.overwrite)


if __name__ == "__main__":
    main()
