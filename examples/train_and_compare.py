"""The headline benchmark from Python: what ``ptc-env benchmark`` runs, reduced to a few seconds.

    python examples/train_and_compare.py            # --quick: one seed per method, 20 episodes, one task
    ptc-env benchmark --help                        # the whole pipeline, its options and the shipped results

:func:`baselines.harness.headline.run` trains the methods of its training plan (``TRAIN_PLAN``: task ->
method -> how; here one seed at small budgets on the disturbed task), evaluates them beside every scripted
row and the task's tuned rows (``TUNED``) on the task's test episodes, and writes the tables and figures.
The numbers of a quick run are not the benchmark's.
"""

from __future__ import annotations

from pathlib import Path

from baselines.harness import headline

if __name__ == "__main__":
    out = Path("results/train_and_compare")
    headline.run(tasks=["consensus_disturbed_v0"], out=out, quick=True)
    print(f"tables and figures under {out}/")
