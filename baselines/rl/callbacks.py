"""The SB3 callbacks and logger of a training run: a tqdm progress bar, the periodic evaluation on fixed
seeds, atomic checkpoints, stopping on request (a signal handler's flag), and a CSV log that appends.

Imports stable-baselines3 at module level: only :func:`baselines.rl.train.train` imports this module,
inside the function, so importing the training code stays free of torch.
"""

from __future__ import annotations

import csv
import math
import os
import time
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import CSVOutputFormat

from .evaluation import evaluate_model
from .run_folder import Normalization, checkpoint_paths, read_csv, repair_csv_tail, save_model

__all__ = [
    "ProgressBar",
    "PTCEval",
    "Checkpoint",
    "StopOnRequest",
    "AppendingCSVOutputFormat",
    "append_csv_row",
    "FAULT_ENV",
]


class AppendingCSVOutputFormat(CSVOutputFormat):
    """SB3's CSV log, continuing an existing file (SB3's own truncates it): the existing header's keys are
    kept, and new keys widen the header and pad the earlier rows, as SB3 does within one run."""

    def __init__(self, filename: str | Path) -> None:
        path = Path(filename)
        keys: list[str] = []
        repair_csv_tail(path)  # a row cut off by a hard kill is dropped, so that the next one is whole
        if path.exists() and path.stat().st_size > 0:
            with open(path) as fh:
                header = fh.readline().rstrip("\n")
            keys = header.split(",") if header else []
        self.file = open(path, "r+" if path.exists() else "w+")
        self.file.seek(0, os.SEEK_END)
        self.keys = keys
        self.separator = ","
        self.quotechar = '"'


def save_checkpoint(model: Any, run: Path, prefix: str = "rl") -> Path:
    """The model and its normalization statistics as ``run/checkpoints/<prefix>_model_<N>_steps.zip`` (the
    statistics first; both atomic). Returns the model path."""
    model_path, stats_path = checkpoint_paths(run, int(model.num_timesteps), prefix)
    vecnorm = model.get_vec_normalize_env()
    if vecnorm is not None:
        Normalization.from_vec_normalize(vecnorm).save(stats_path)
    save_model(model, model_path)
    return model_path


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

    def __init__(
        self, config: Any, residual: Any, episodes: int, seed: int, every: int, out: Path, verbose: int = 1
    ) -> None:
        super().__init__(verbose)
        self.config, self.residual, self.episodes, self.seed = config, residual, int(episodes), int(seed)
        self.every, self.out = max(int(every), 1), out
        self.best = -math.inf
        self._next = 0
        self.history: list[dict[str, Any]] = []

    def _evaluate(self) -> None:
        vecnorm = self.model.get_vec_normalize_env()
        res = evaluate_model(self.model, self.config, vecnorm, self.seed, self.episodes, self.residual)
        row = {
            "timesteps": int(self.num_timesteps),
            "wall_s": round(time.time() - self._t0, 2),
            **{k: res[k] for k in ("mean_return", "std_return", "mean_e_tf", "median_e_tf", "diverged")},
            **{k: res[k] for k in res if k.startswith(("success_", "median_T_s_"))},
        }
        self.history.append(row)
        append_csv_row(self.out / "evaluations.csv", row)
        for k in ("mean_return", "mean_e_tf", "diverged", "success_1e-2"):
            self.logger.record(f"eval/{k}", row[k])
        if row["mean_return"] > self.best:
            self.best = row["mean_return"]
            if vecnorm is not None:
                Normalization.from_vec_normalize(vecnorm).save(self.out / "best_vecnormalize.json")
            save_model(self.model, self.out / "best_model.zip")
        if self.verbose:
            from tqdm.auto import tqdm

            tqdm.write(
                f"[eval] t={row['timesteps']:>9d}  return {row['mean_return']:10.3f} +- "
                f"{row['std_return']:.3f}   ||e(t_f)|| median {row['median_e_tf']:.3g}   "
                f"success(1e-2) {row['success_1e-2']:.2f}   diverged {row['diverged']:.2f}"
            )

    def _on_training_start(self) -> None:
        self._t0 = time.time()
        self._next = self.num_timesteps
        # Resumed: the best so far of this run folder's evaluations (the folder holds one run: train()
        # refuses a folder of another run), which is what best_model.zip is.
        if self.out.joinpath("evaluations.csv").exists() and self.out.joinpath("best_model.zip").exists():
            rows = read_csv(self.out / "evaluations.csv", "the periodic evaluations of ptc-env train",
                            columns=("mean_return",), numbers=("mean_return",))  # fmt: skip
            self.best = max((r["mean_return"] for r in rows), default=-math.inf)
        self._evaluate()
        self._next = self.num_timesteps + self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._evaluate()
            self._next += self.every * max(1, (self.num_timesteps - self._next) // self.every + 1)
        return True


#: Fault injection for the kill tests (tools/kill_train.py): ``PTC_ENV_FAULT=exit_after_checkpoint:K``
#: makes the K-th periodic checkpoint of the process (K = 1 if omitted) end it with ``os._exit(FAULT_EXIT)``
#: right after the checkpoint is saved, before the rollout's row reaches progress.csv: a hard kill at the
#: one moment a checkpoint is newer than the log. Read once when the callback is made; unset, it costs nothing.
FAULT_ENV = "PTC_ENV_FAULT"
FAULT_EXIT = 86


def _fault_after_checkpoint() -> int | None:
    """K of ``PTC_ENV_FAULT=exit_after_checkpoint[:K]``, or None."""
    name, _, k = os.environ.get(FAULT_ENV, "").partition(":")
    if name != "exit_after_checkpoint":
        return None
    return int(k) if k.isdigit() and int(k) > 0 else 1


class Checkpoint(BaseCallback):
    """Every ``every`` timesteps: :func:`save_checkpoint` (atomic; replaces SB3's CheckpointCallback)."""

    def __init__(self, every: int, run: Path) -> None:
        super().__init__()
        self.every, self.run = max(int(every), 1), Path(run)
        self._exit_at = _fault_after_checkpoint()

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            save_checkpoint(self.model, self.run)
            self._next = (self.num_timesteps // self.every + 1) * self.every
            if self._exit_at is not None:
                self._exit_at -= 1
                if self._exit_at == 0:
                    os._exit(FAULT_EXIT)
        return True


class StopOnRequest(BaseCallback):
    """Stops learning at the next step once ``requested()`` is true (a signal handler's flag, a
    ``threading.Event``'s ``is_set``); training then saves as usual."""

    def __init__(self, requested: Any) -> None:
        super().__init__()
        self.requested = requested

    def _on_step(self) -> bool:
        return not self.requested()
