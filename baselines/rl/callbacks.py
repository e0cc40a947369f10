"""The SB3 callbacks of a training run: a tqdm progress bar and the periodic evaluation on fixed seeds.

Imports stable-baselines3 at module level: only :func:`baselines.rl.train.train` imports this module,
inside the function, so importing the training code stays free of torch.
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from .evaluation import evaluate_model

__all__ = ["ProgressBar", "PTCEval", "append_csv_row"]


def append_csv_row(path: Path, row: dict[str, Any]) -> None:
    """Append ``row`` to the CSV file ``path`` (the header first when the file is new); floats with repr
    precision. Rows of one file must have the same keys."""
    new = not path.exists()
    with open(path, "a", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        if new:
            w.writerow(row)
        w.writerow(repr(v) if isinstance(v, float) else v for v in row.values())


class ProgressBar(BaseCallback):
    """tqdm progress over timesteps (SB3's own bar needs rich, which may be missing)."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total
        self.bar = None

    def _on_training_start(self) -> None:
        from tqdm.auto import tqdm

        self.bar = tqdm(
            total=self.total,
            initial=self.num_timesteps,
            unit="step",
            unit_scale=True,
            dynamic_ncols=True,
            desc="train",
        )
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        self.bar.update(self.num_timesteps - self._last)
        self._last = self.num_timesteps
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


class PTCEval(BaseCallback):
    """Every ``every`` timesteps (and at the start): deterministic episodes on fixed seeds, with the
    training normalization statistics; rows appended to evaluations.csv; best model kept."""

    def __init__(self, raw_env: Any, seed: int, every: int, out: Path, verbose: int = 1) -> None:
        super().__init__(verbose)
        self.raw_env, self.seed, self.every, self.out = raw_env, seed, max(int(every), 1), out
        self.best = -math.inf
        self._next = 0
        self.history: list[dict[str, Any]] = []

    def _evaluate(self) -> None:
        vecnorm = self.model.get_vec_normalize_env()
        res = evaluate_model(self.model, self.raw_env, vecnorm, self.seed)
        row = {
            "timesteps": int(self.num_timesteps),
            "wall_s": round(time.time() - self._t0, 2),
            **{k: res[k] for k in ("mean_return", "std_return", "mean_e_tf", "median_e_tf", "diverged")},
        }
        self.history.append(row)
        append_csv_row(self.out / "evaluations.csv", row)
        for k in ("mean_return", "mean_e_tf", "diverged"):
            self.logger.record(f"eval/{k}", row[k])
        if row["mean_return"] > self.best:
            self.best = row["mean_return"]
            self.model.save(self.out / "best_model.zip")
            if vecnorm is not None:
                vecnorm.save(str(self.out / "best_vecnormalize.pkl"))
        if self.verbose:
            from tqdm.auto import tqdm

            tqdm.write(
                f"[eval] t={row['timesteps']:>9d}  return {row['mean_return']:10.3f} +- "
                f"{row['std_return']:.3f}   ||e(t_f)|| median {row['median_e_tf']:.3g}   "
                f"diverged {row['diverged']:.2f}"
            )

    def _on_training_start(self) -> None:
        self._t0 = time.time()
        self._next = self.num_timesteps
        if self.out.joinpath("evaluations.csv").exists():  # resumed: keep the best so far
            try:
                with open(self.out / "evaluations.csv") as fh:
                    self.best = max(float(r["mean_return"]) for r in csv.DictReader(fh))
            except (ValueError, KeyError):
                pass
        self._evaluate()
        self._next = self.num_timesteps + self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._evaluate()
            self._next += self.every * max(1, (self.num_timesteps - self._next) // self.every + 1)
        return True
