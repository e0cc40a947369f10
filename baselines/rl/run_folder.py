"""Run folders of ``baselines.rl.train.train``: their layout, atomic writes, the normalization statistics
without pickle, reading config.yaml, and the env configuration's YAML round trip.

A run folder (``RUN_FILES`` and ``RUN_DIRS`` name what training writes there)::

    config.yaml                 the resolved setup, fixed at creation (rewritten on resume with the same
                                setup), with the timesteps target and where learning stops
                                (``timesteps_planned``: whole rollouts); ``timesteps_history`` lists
                                the target set at creation and every one a resume gave explicitly
    command.txt                 one line per training command (appended on resume)
    model.zip                   the final model: of the last run that finished, or of the newest
                                interrupted one while none has finished
    vecnormalize.json           its normalization statistics
    eval.json                   its final evaluation (only written when a run finishes)
    model.prev.zip, vecnormalize.prev.json, eval.prev.json
                                the previous final model, kept when a resumed run finishes
    best_model.zip, best_vecnormalize.json
                                the best periodic evaluation of this run folder's runs
    evaluations.csv             the periodic evaluations (appended on resume; a resume sets the rows
                                at or after its checkpoint's step count aside, in evaluations.discarded.csv,
                                and evaluates again from there)
    logs/progress.csv           SB3's log (appended on resume, each resume marked by a ``resume/*`` row);
                                TensorBoard event files if requested
    .ptc-env.lock               present only while a command writes the folder (baselines.outlock)
    checkpoints/rl_model_<N>_steps.zip, checkpoints/rl_model_vecnormalize_<N>_steps.json
                                periodic checkpoints, one on interruption and one at the end (a run
                                resumed from an older checkpoint replaces those of the same step count)

Paths that point inside the run folder are recorded relative to it (:func:`relative_to_run`; ``.`` is the
folder itself): command.txt's ``--out`` / ``--resume`` values, config.yaml's ``resumed_from`` and
``timesteps_history[].from``, so a moved or copied run folder still reads true.

Every file is written atomically (:func:`atomic_open`: a temporary file in the same folder, then
``os.replace``), the statistics before their model, so a model file that exists is complete and its
statistics exist. The statistics are JSON (:class:`Normalization`), read without pickle; an SB3
``model.zip`` itself holds cloudpickle data (loading it can run code): load only models from a trusted
source. Old run folders with ``vecnormalize.pkl`` load only with ``allow_pickle=True`` (a warning), or
convert them once with :func:`convert_pickled_normalization`.

The env is saved as the keyword arguments of :func:`ptc_env.make_config` (:func:`kwargs_for_yaml`) and
rebuilt from them (:func:`env_config_from_kwargs`); :func:`resolved_env` records what the env actually was,
:func:`package_versions` the package versions. Module-level imports are light.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shlex
import shutil
import sys
import tempfile
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import asdict, dataclass, fields, is_dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from .._jsonable import plain

__all__ = [
    "RunFileError",
    "read_yaml",
    "read_json",
    "read_csv",
    "repair_csv_tail",
    "require_sections",
    "require_types",
    "is_real",
    "check_model_archive",
    "relative_to_run",
    "relative_command",
    "find_run_files",
    "find_resume_point",
    "load_run_config",
    "env_config_from_kwargs",
    "kwargs_for_yaml",
    "resolved_env",
    "package_versions",
    "Normalization",
    "load_normalization",
    "convert_pickled_normalization",
    "atomic_open",
    "RUN_FILES",
    "RUN_DIRS",
]

RUN_FILES = (
    "config.yaml",
    "command.txt",
    "model.zip",
    "vecnormalize.json",
    "eval.json",
    "model.prev.zip",
    "vecnormalize.prev.json",
    "eval.prev.json",
    "best_model.zip",
    "best_vecnormalize.json",
    "evaluations.csv",
    "evaluations.discarded.csv",
    "vecnormalize.pkl",  # older run folders
    "best_vecnormalize.pkl",
)
RUN_DIRS = ("logs", "checkpoints")
_CKPT = re.compile(r"^(?P<prefix>.+)_model_(?P<steps>\d+)_steps\.zip$")
PICKLE_WARNING = (
    "{path} is a pickle: loading it can run arbitrary code; load it only if it comes from a trusted source "
    "(convert_pickled_normalization writes the JSON statistics next to it)"
)


# ------------------------------------------------------------------ reading a run's files
class RunFileError(ValueError):
    """A file of a run folder that cannot be read as what it should be. The message starts with the file's
    path and says what was expected, so a damaged or foreign file is named instead of failing deep inside
    a parser (YAML, JSON, SB3's loader) with a message that names neither."""


def read_yaml(path: str | Path, what: str, complete: bool = False) -> Any:
    """The YAML document in ``path``; ``what`` (e.g. "the run configuration") names it in the error.
    ``complete``: the file is one that its writer always ends with a line end (config.yaml), so one
    without is a cut-off file, refused (a YAML prefix may still parse, with a shortened last value)."""
    import yaml

    return _read(path, what, "YAML", yaml.safe_load, yaml.YAMLError, complete)


def read_json(path: str | Path, what: str) -> Any:
    """The JSON document in ``path``; ``what`` names it in the error (a truncated file is reported with
    its name, not as a bare decoder position)."""
    return _read(path, what, "JSON", json.loads, json.JSONDecodeError)


def read_csv(
    path: str | Path, what: str, columns: tuple[str, ...] = (), numbers: tuple[str, ...] | bool = ()
) -> list[dict]:
    """The rows of the CSV file ``path`` as dicts; ``what`` names it in the error. Every row must have the
    header's number of fields, the header every name in ``columns``; the ``numbers`` columns (True: every
    column) are returned as floats (an empty cell as NaN; ``inf`` as written). A truncated, ragged or
    non-numeric file raises :class:`RunFileError` naming the file, the line and what was expected."""
    import csv

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
        if text and not text.endswith("\n"):
            raise RunFileError(f"{path}: cut off (its last line has no line end); expected {what}")
        reader = csv.reader(text.splitlines(keepends=True))
        header = next(reader, None)
        body = list(reader)
    except (csv.Error, UnicodeDecodeError) as exc:
        raise RunFileError(f"{path}: not valid CSV; expected {what} ({_first_line(exc)})") from exc
    needed = tuple(columns) + (tuple(numbers) if isinstance(numbers, tuple) else ())
    if not header:
        if needed:
            raise RunFileError(f"{path}: empty; expected {what} (a header with {', '.join(map(repr, needed))})")
        return []
    missing = [c for c in needed if c not in header]
    if missing:
        raise RunFileError(f"{path}: {what} has no {missing[0]!r} column (its header: {','.join(header)[:200]})")
    numbers = tuple(header) if numbers is True else tuple(numbers or ())
    rows = []
    for k, cells in enumerate(body, start=2):
        if not cells:  # a blank line, as csv.DictReader skips it
            continue
        if len(cells) != len(header):
            raise RunFileError(
                f"{path}: line {k} has {len(cells)} fields, the header {len(header)}; expected {what} (a row cut "
                f"off, or two writers in one file)"
            )
        row = dict(zip(header, cells, strict=True))
        for c in numbers:
            row[c] = _csv_number(row[c], path, k, c, what)
        rows.append(row)
    return rows


def _csv_number(text: str, path: Path, line: int, column: str, what: str) -> float:
    if text == "":
        return float("nan")
    try:
        return float(text)
    except ValueError:
        raise RunFileError(
            f"{path}: line {line}, column {column!r} is {text[:40]!r}; expected a number in {what}"
        ) from None


def repair_csv_tail(path: str | Path) -> bool:
    """Drop the last line of a log that a hard kill cut off: every row is written with its line end, so a
    last line without one was being written (its field count can look whole while a value is cut short).
    The rows before it are untouched; appending then starts a whole row. True if the file was changed."""
    path = Path(path)
    if not path.is_file():
        return False
    data = path.read_bytes()
    if not data or data.endswith(b"\n"):
        return False
    with atomic_open(path, "wb") as fh:
        fh.write(data[: data.rfind(b"\n") + 1])
    return True


def _read(path: str | Path, what: str, kind: str, load: Any, error: type[Exception], complete: bool = False) -> Any:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
        if complete and text and not text.endswith("\n"):
            raise RunFileError(f"{path}: cut off (its last line has no line end); expected {what}")
        return load(text)
    except (error, UnicodeDecodeError, RecursionError) as exc:
        raise RunFileError(f"{path}: not valid {kind}; expected {what} ({_first_line(exc)})") from exc


def require_sections(doc: Any, path: str | Path, what: str, keys: Iterable[str]) -> None:
    """Raise :class:`RunFileError` unless ``doc`` is a mapping holding every dotted key in ``keys``
    (``"observation.slices"``): the readers index these sections, and a missing one would surface as a
    bare ``KeyError``."""
    if not isinstance(doc, Mapping):
        raise RunFileError(f"{path}: not {what} (expected a mapping, got {type(doc).__name__})")
    for key in keys:
        node: Any = doc
        for part in key.split("."):
            if not isinstance(node, Mapping) or part not in node:
                raise RunFileError(f"{path}: {what} has no {key!r} section (expected one written by ptc-env train)")
            node = node[part]


def _is_reals(value: Any) -> bool:
    return isinstance(value, list) and all(is_real(v) for v in value)


def _section(doc: Any, key: str) -> Any:
    for part in key.split("."):
        doc = doc[part]
    return doc


def is_real(value: Any) -> bool:
    """A real number as a run file holds one (not a bool, not a string)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def require_types(
    doc: Any, path: str | Path, what: str, kinds: Mapping[str, tuple[Callable[[Any], bool], str]]
) -> None:
    """:func:`require_sections` of the keys of ``kinds``, then each value checked: ``kinds[key] = (check,
    what it should be)``; a value that fails is :class:`RunFileError` naming the file, the key and the type
    expected (a wrong-typed value would otherwise be coerced, or fail deep inside its user)."""
    require_sections(doc, path, what, kinds)
    for key, (check, expected) in kinds.items():
        value = _section(doc, key)
        if not check(value):
            raise RunFileError(f"{path}: {what}'s {key!r} is {repr(value)[:60]}; expected {expected}")


_MODEL_ENTRIES = ("data", "policy.pth")  # what stable_baselines3 save_to_zip_file writes and load reads


def check_model_archive(path: str | Path) -> Path:
    """``path`` if it is a complete SB3 model archive: a zip whose entries pass their CRC check and include
    ``data`` and ``policy.pth``. Checked before SB3 loads it, since SB3 reports a foreign zip as
    ``AssertionError: No data found`` and a truncated one as a bare ``BadZipFile``."""
    import zipfile

    path = Path(path)
    expected = f"an SB3 model archive of ptc-env train (a zip with {' and '.join(_MODEL_ENTRIES)})"
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            bad = zf.testzip()
    except (zipfile.BadZipFile, EOFError) as exc:
        raise RunFileError(f"{path}: not {expected}; it is not a readable zip ({_first_line(exc)})") from exc
    if bad is not None:
        raise RunFileError(f"{path}: not {expected}; its entry {bad!r} is damaged")
    missing = [n for n in _MODEL_ENTRIES if n not in names]
    if missing:
        raise RunFileError(f"{path}: not {expected}; it has no {' or '.join(map(repr, missing))}")
    return path


def _first_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


# ------------------------------------------------------------------ paths recorded in a run folder
PATH_OPTIONS = ("--out", "--resume")  # the options of ptc-env train whose value is a path


def relative_to_run(path: str | Path, run: str | Path) -> str:
    """``path`` relative to the run folder ``run`` where it points inside it (``.`` for the folder itself),
    else as given: the folder's records then hold no location it was written at."""
    try:
        rel = Path(path).absolute().resolve().relative_to(Path(run).absolute().resolve())
    except (ValueError, OSError):
        return str(path)
    return rel.as_posix()


def relative_command(command: str, run: str | Path) -> str:
    """A ``ptc-env train`` command line with its path options' values (``--out X``, ``--resume=X``) made
    :func:`relative_to_run`; other arguments, and a line that is not shell syntax, are kept as given."""
    try:
        tokens = shlex.split(command)
    except ValueError:
        return command
    out: list[str] = []
    path_next = False
    for tok in tokens:
        flag, eq, value = tok.partition("=")
        if path_next:
            tok = relative_to_run(tok, run)
        elif eq and flag in PATH_OPTIONS:
            tok = f"{flag}={relative_to_run(value, run)}"
        path_next = tok in PATH_OPTIONS
        out.append(tok)
    return shlex.join(out)


# ------------------------------------------------------------------ atomic writes
_UMASK = os.umask(0o022)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w") -> Iterator[IO]:
    """``open(path, mode)`` that replaces ``path`` only when the block completes: writes a temporary file in
    the same folder, flushes it to disk, then ``os.replace``; on an exception the temporary file is removed
    and ``path`` is untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # as open() would create it (mkstemp makes it private)
        with os.fdopen(fd, mode) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def remove_partial_writes(folder: str | Path) -> list[Path]:
    """Remove the temporary files that :func:`atomic_open` left under ``folder`` when its writer was killed
    mid-write (``.<name>.<random>.tmp``); the files they were to replace are untouched. Only for a folder
    that no live writer holds (its lock taken). Returns what was removed."""
    removed = []
    for tmp in Path(folder).rglob(".*.tmp"):
        if tmp.is_file():
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
    return removed


def atomic_copy(src: Path, dst: Path) -> None:
    with open(src, "rb") as fi, atomic_open(dst, "wb") as fo:
        shutil.copyfileobj(fi, fo)


def save_model(model: Any, path: Path) -> None:
    """``model.save`` atomically (SB3 writes to the open file)."""
    with atomic_open(path, "wb") as fh:
        model.save(fh)


# ------------------------------------------------------------------ normalization statistics
@dataclass
class Normalization:
    """The statistics and settings of an SB3 ``VecNormalize`` (Box observations), as plain numbers.

    ``normalize_obs`` is VecNormalize's own formula; :meth:`to_vec_normalize` rebuilds a VecNormalize around
    a venv (to resume training), :meth:`from_vec_normalize` reads one. Saved as JSON (floats round-trip
    exactly)."""

    obs_mean: np.ndarray
    obs_var: np.ndarray
    obs_count: float
    ret_mean: float
    ret_var: float
    ret_count: float
    clip_obs: float
    clip_reward: float
    gamma: float
    epsilon: float
    norm_obs: bool
    norm_reward: bool
    training: bool = False

    FORMAT = "ptc-env/vecnormalize"
    VERSION = 1
    REALS = ("clip_obs", "clip_reward", "gamma", "epsilon")  # VecNormalize's settings, in its own names
    FLAGS = ("norm_obs", "norm_reward")

    @classmethod
    def from_vec_normalize(cls, vn: Any) -> Normalization:
        if isinstance(vn.obs_rms, dict):
            raise ValueError("only Box observations are supported (VecNormalize.obs_rms is a dict)")
        return cls(
            obs_mean=np.asarray(vn.obs_rms.mean, dtype=np.float64).copy(),
            obs_var=np.asarray(vn.obs_rms.var, dtype=np.float64).copy(),
            obs_count=float(vn.obs_rms.count),
            ret_mean=float(vn.ret_rms.mean),
            ret_var=float(vn.ret_rms.var),
            ret_count=float(vn.ret_rms.count),
            **cls._settings_of(lambda k: getattr(vn, k)),
        )

    @classmethod
    def _settings_of(cls, get: Any) -> dict[str, Any]:
        """VecNormalize's constructor settings, each read by ``get(name)``, as floats and bools."""
        return {k: float(get(k)) for k in cls.REALS} | {k: bool(get(k)) for k in cls.FLAGS}

    def to_vec_normalize(self, venv: Any, training: bool = True) -> Any:
        from stable_baselines3.common.vec_env import VecNormalize

        vn = VecNormalize(venv, training=training, **{k: getattr(self, k) for k in (*self.FLAGS, *self.REALS)})
        if vn.obs_rms.mean.shape != self.obs_mean.shape:
            raise ValueError(
                f"normalization statistics of shape {self.obs_mean.shape} for observations of shape "
                f"{vn.obs_rms.mean.shape}"
            )
        vn.obs_rms.mean, vn.obs_rms.var, vn.obs_rms.count = self.obs_mean.copy(), self.obs_var.copy(), self.obs_count
        vn.ret_rms.mean, vn.ret_rms.var, vn.ret_rms.count = (
            np.float64(self.ret_mean),
            np.float64(self.ret_var),
            self.ret_count,
        )
        return vn

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        if not self.norm_obs:
            return obs
        o = np.clip((obs - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon), -self.clip_obs, self.clip_obs)
        return o.astype(np.float32)

    def to_json(self) -> dict[str, Any]:
        return {
            "format": self.FORMAT,
            "version": self.VERSION,
            "obs_rms": {"mean": self.obs_mean.tolist(), "var": self.obs_var.tolist(), "count": self.obs_count},
            "ret_rms": {"mean": self.ret_mean, "var": self.ret_var, "count": self.ret_count},
            **{k: getattr(self, k) for k in (*self.REALS, *self.FLAGS)},
        }

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> Normalization:
        """The statistics of a ``to_json`` document; ValueError / KeyError / TypeError naming what is wrong
        (a missing key, a wrong-typed value, mean and variance of different shapes)."""
        version = doc.get("version", 0)
        if doc.get("format") != cls.FORMAT or not is_real(version) or version > cls.VERSION:
            raise ValueError(f"not {cls.FORMAT} version <= {cls.VERSION} statistics: {doc.get('format')!r}")
        o, r = doc["obs_rms"], doc["ret_rms"]
        vectors = (o["mean"], o["var"])
        numbers = {"obs_rms.count": o["count"], **{f"ret_rms.{k}": r[k] for k in ("mean", "var", "count")}}
        numbers |= {k: doc[k] for k in cls.REALS}
        bad = [k for k, v in numbers.items() if not is_real(v)]
        bad += [k for k in cls.FLAGS if not isinstance(doc[k], bool)]
        bad += [f"obs_rms.{k}" for k, v in zip(("mean", "var"), vectors) if not _is_reals(v)]
        if bad:
            raise ValueError(f"{bad[0]} is {repr(_section(doc, bad[0]))[:40]}: of the wrong type")
        if not all(math.isfinite(v) for v in [*vectors[0], *vectors[1], o["count"], r["count"]]):
            raise ValueError("obs_rms or ret_rms holds a value that is not finite")
        if len(vectors[0]) != len(vectors[1]):
            raise ValueError(f"obs_rms.mean has {len(vectors[0])} entries, obs_rms.var {len(vectors[1])}")
        return cls(
            obs_mean=np.asarray(o["mean"], dtype=np.float64),
            obs_var=np.asarray(o["var"], dtype=np.float64),
            obs_count=float(o["count"]),
            ret_mean=float(r["mean"]),
            ret_var=float(r["var"]),
            ret_count=float(r["count"]),
            **cls._settings_of(doc.__getitem__),
        )

    def save(self, path: str | Path) -> Path:
        """Write the JSON statistics to ``path`` atomically."""
        with atomic_open(path, "w") as fh:
            json.dump(self.to_json(), fh, indent=1)
        return Path(path)


def load_normalization(path: str | Path, allow_pickle: bool = False) -> Normalization:
    """The statistics in ``path``: our JSON; an older ``.pkl`` (a pickled VecNormalize) only with
    ``allow_pickle=True``, with a warning."""
    path = Path(path)
    if path.suffix == ".pkl":
        if not allow_pickle:
            raise ValueError(PICKLE_WARNING.format(path=path) + "; pass allow_pickle=True (--trust-pickle) to load it")
        import pickle

        warnings.warn(PICKLE_WARNING.format(path=path), UserWarning, stacklevel=2)
        with open(path, "rb") as fh:
            return Normalization.from_vec_normalize(pickle.load(fh))
    doc = read_json(path, "normalization statistics")
    try:
        return Normalization.from_json(doc)
    except (KeyError, TypeError, AttributeError, ValueError) as exc:
        detail = f"no {exc}" if isinstance(exc, KeyError) else _first_line(exc)
        raise RunFileError(
            f"{path}: not normalization statistics of ptc-env train ({Normalization.FORMAT}: {detail})"
        ) from exc


def convert_pickled_normalization(path: str | Path) -> list[Path]:
    """Write ``*.json`` statistics next to every ``*.pkl`` one of a run folder (or next to one ``.pkl``),
    so the run loads without pickle. Loads the pickles: use only on run folders from a trusted source."""
    p = Path(path)
    pkls = [p] if p.suffix == ".pkl" else sorted([*p.glob("*vecnormalize*.pkl"), *p.glob("checkpoints/*.pkl")])
    written = []
    for pkl in pkls:
        written.append(load_normalization(pkl, allow_pickle=True).save(pkl.with_suffix(".json")))
    return written


# ------------------------------------------------------------------ finding a run's files
def _statistics_for(model: Path) -> Path:
    """The statistics file (``.json``) that goes with a model file."""
    m = _CKPT.match(model.name)
    if m:  # SB3 CheckpointCallback naming
        return model.with_name(f"{m['prefix']}_model_vecnormalize_{m['steps']}_steps.json")
    if model.stem.startswith("best_model"):
        return model.with_name("best_vecnormalize.json")
    if model.name == "model.prev.zip":
        return model.with_name("vecnormalize.prev.json")
    return model.with_name("vecnormalize.json")


def find_run_files(path: str | Path, allow_pickle: bool = False) -> tuple[Path, Path, Path]:
    """(model.zip, vecnormalize.json, config.yaml) of a run folder, a model path or a checkpoint path.

    A checkpoint ``runs/X/checkpoints/rl_model_1000_steps.zip`` pairs with
    ``rl_model_vecnormalize_1000_steps.json`` next to it and with ``runs/X/config.yaml``. Where only an
    older ``.pkl`` exists, it is returned with ``allow_pickle=True`` and refused otherwise."""
    p = Path(path)
    if p.is_dir():
        model, run = p / "model.zip", p
    else:
        model = p if p.suffix == ".zip" else p.with_suffix(".zip")
        run = model.parent.parent if model.parent.name == "checkpoints" else model.parent
    vecnorm = _statistics_for(model)
    config = run / "config.yaml"
    pkl = vecnorm.with_suffix(".pkl")
    if not vecnorm.exists() and pkl.exists():
        if not allow_pickle:
            raise ValueError(
                f"learned policy {str(path)!r}: its normalization statistics are only in {pkl}, a pickle "
                f"(loading it can run arbitrary code); if it comes from a trusted source, pass "
                f"allow_pickle=True (--trust-pickle) or convert it once with convert_pickled_normalization"
            )
        vecnorm = pkl
    for f in (model, vecnorm, config):
        if not f.exists():
            raise FileNotFoundError(f"learned policy {str(path)!r}: missing {f}")
    return model, vecnorm, config


def checkpoint_paths(run: Path, steps: int, prefix: str = "rl") -> tuple[Path, Path]:
    """(model, statistics) of the checkpoint at ``steps`` in ``run/checkpoints``."""
    d = Path(run) / "checkpoints"
    return d / f"{prefix}_model_{steps}_steps.zip", d / f"{prefix}_model_vecnormalize_{steps}_steps.json"


def list_checkpoints(run: str | Path, allow_pickle: bool = False) -> list[tuple[int, Path]]:
    """The complete checkpoints of a run folder (a model and its statistics), as (steps, model path),
    oldest first."""
    out = []
    for f in (Path(run) / "checkpoints").glob("*_model_*_steps.zip"):
        m = _CKPT.match(f.name)
        if not m or "vecnormalize" in m["prefix"]:
            continue
        stats = _statistics_for(f)
        if stats.exists() or (allow_pickle and stats.with_suffix(".pkl").exists()):
            out.append((int(m["steps"]), f))
    return sorted(out)


def find_resume_point(path: str | Path, allow_pickle: bool = False) -> tuple[Path, Path, Path]:
    """What ``--resume path`` continues from: a checkpoint or model file as given; for a run folder, its
    newest complete checkpoint (the interrupted and the finished runs write one), else its model.zip."""
    p = Path(path)
    if p.is_dir():
        ckpts = list_checkpoints(p, allow_pickle)
        if ckpts:
            return find_run_files(ckpts[-1][1], allow_pickle)
    return find_run_files(p, allow_pickle)


def load_run_config(
    path: str | Path,
    require: tuple[str, ...] = (),
    types: Mapping[str, tuple[Callable[[Any], bool], str]] | None = None,
) -> dict[str, Any]:
    """The resolved config.yaml of a run (folder, model or checkpoint path). ``require``: dotted keys the
    caller reads (``"observation.slices"``), checked here so that a missing one names the file; ``types``:
    keys whose values are checked too (:func:`require_types`)."""
    p = Path(path)
    if p.suffix in (".yaml", ".yml"):
        cfg = p
    else:
        run = p if p.is_dir() else (p.parent.parent if p.parent.name == "checkpoints" else p.parent)
        cfg = run / "config.yaml"
        if not cfg.exists():
            raise FileNotFoundError(f"learned policy {str(path)!r}: missing {cfg}")
    doc = read_yaml(cfg, "a run configuration", complete=True)
    require_sections(doc, cfg, "the run configuration", require)
    if types:
        require_types(doc, cfg, "the run configuration", types)
    return doc


def kwargs_for_yaml(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """Env keyword arguments that ``ptc_env.make_config`` can rebuild from YAML (names, numbers, lists)."""
    from ptc_env.disturbances import Disturbance
    from ptc_env.reward import RewardConfig

    out: dict[str, Any] = {}
    for k, v in kwargs.items():
        if k == "reward" and isinstance(v, RewardConfig):
            if v.fn is not None:
                raise ValueError("a reward with a custom fn cannot be saved in config.yaml; use the weights")
            v = {f.name: getattr(v, f.name) for f in fields(v) if f.name != "fn"}
        elif k == "disturbance" and isinstance(v, Disturbance):
            if not is_dataclass(v):
                raise ValueError(f"disturbance {v!r} cannot be saved in config.yaml; use a name or a dataclass one")
            v = {"name": v.name, **asdict(v)}
        elif callable(v) and not isinstance(v, (str, bytes)):
            raise ValueError(f"env option {k}={v!r} (a callable) cannot be saved in config.yaml")
        elif hasattr(v, "adjacency"):
            raise ValueError(f"env option {k}: pass a graph preset name, not a Graph object, to train()")
        out[k] = plain(v)
    return out


def env_config_from_kwargs(kwargs: Mapping[str, Any]):
    """``ptc_env.make_config`` of saved (YAML) env keyword arguments: reward and disturbance dicts rebuilt."""
    import ptc_env
    from ptc_env.disturbances import make_disturbance
    from ptc_env.reward import RewardConfig

    kw = dict(kwargs)
    if isinstance(kw.get("reward"), Mapping):
        kw["reward"] = RewardConfig(**kw["reward"])
    dist = kw.get("disturbance")
    if isinstance(dist, Mapping):
        d = dict(dist)
        kw["disturbance"] = type(make_disturbance(d.pop("name")))(**d)  # the named class, with the saved fields
    for key in ("initial_range",):
        if isinstance(kw.get(key), list):
            kw[key] = tuple(kw[key])
    if isinstance(kw.get("initial_state"), list):
        kw["initial_state"] = np.asarray(kw["initial_state"], dtype=float)
    if isinstance(kw.get("leader_state"), list):
        kw["leader_state"] = np.asarray(kw["leader_state"], dtype=float)
    return ptc_env.make_config(**kw)


def resolved_env(cfg) -> dict[str, Any]:
    """What the env actually is (informational; the rebuild uses the keyword arguments)."""
    return plain(
        {
            "scenario": cfg.scenario,
            "n_followers": cfg.n_followers,
            "order": cfg.order,
            "t_f": cfg.t_f,
            "dt": cfg.dt,
            "substeps": cfg.substeps,
            "integrator": cfg.integrator,
            "horizon": cfg.horizon,
            "max_steps": cfg.max_steps,
            "comm_delay": cfg.comm_delay,
            "comm_dropout": cfg.comm_dropout,
            "disturbance": cfg.disturbance.name,
            "initial_state": cfg.initial_state if isinstance(cfg.initial_state, str) else "array/callable",
            "initial_range": list(cfg.initial_range),
            "action_mode": cfg.action_mode,
            "action_bound": cfg.action_bound,
            "normalize_actions": cfg.normalize_actions,
            "observation_fields": list(cfg.observation_fields),
            "obs_dtype": cfg.obs_dtype,
            "reward": {f.name: getattr(cfg.reward, f.name) for f in fields(cfg.reward) if f.name != "fn"},
            "graph": {"adjacency": cfg.graph.adjacency, "leader_weights": cfg.graph.leader_weights},
            "divergence_bound": cfg.divergence_bound,
        }
    )


def package_versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    import ptc_env

    return {
        "ptc_env": ptc_env.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "torch": str(torch.__version__),
        "numpy": np.__version__,
        "gymnasium": gymnasium.__version__,
        "python": sys.version.split()[0],
    }
