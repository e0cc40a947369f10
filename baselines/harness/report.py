"""Results folders: what may be written where, and the one way a table, its data and its figures are written.

A results folder, given on the command line or to a library call, must be a folder, writable and empty
(lock files aside) unless the user asks to replace what is there (:func:`check_out_folder`,
:func:`checked_out`: checked before any work); that is what keeps the tables of two runs from being mixed.
A report (:func:`write_report`) is its text files (Markdown tables, CSV, JSON, written in the order given)
and then its figures, all under one lock of the folder (:func:`baselines.outlock.out_lock`), so a second
writer is refused rather than interleaved. Figures need matplotlib (the ``plots`` extra); without it the
tables are written and a line says why there are no figures (:func:`have_matplotlib`).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._jsonable import json_default
from ..outlock import is_lock_file, out_lock

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

__all__ = [
    "OutFolderError",
    "check_out_folder",
    "checked_out",
    "json_text",
    "have_matplotlib",
    "save_figures",
    "write_report",
]

NO_MATPLOTLIB = "(matplotlib not installed: no figures; pip install 'ptc-env[plots]')"


class OutFolderError(ValueError):
    """A results folder that cannot take a report: a file, not writable, or holding results already."""


def check_out_folder(out: str | Path, *, overwrite: bool, option: str = "--out", replace: str = "--overwrite") -> Path:
    """``out`` made ready for a report: refused (:class:`OutFolderError`, naming ``option``) when it is a file,
    not writable, or not empty (lock files aside) unless ``overwrite``; created otherwise. ``replace`` is how
    the refusal says to replace what is there."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutFolderError(f"{option} {out} is a file; name a folder")
    if out.is_dir() and any(not is_lock_file(p) for p in out.iterdir()) and not overwrite:
        raise OutFolderError(f"{option} {out} is not empty; pass {replace} to replace its results, or another {option}")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".ptc-env-write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as exc:
        raise OutFolderError(f"{option} {out} is not writable ({exc.strerror or exc})") from None
    return out


def checked_out(out: str | Path | None, overwrite: bool) -> Path | None:
    """A library call's ``out`` made ready as :func:`check_out_folder` does, the refusal in the call's own names
    (``out``, ``overwrite=True``); None (no files) stays None."""
    return None if out is None else check_out_folder(out, overwrite=overwrite, option="out", replace="overwrite=True")


def json_text(data: Any) -> str:
    """A report's JSON: indented, numpy values and paths as plain JSON (:func:`baselines._jsonable.json_default`)."""
    return json.dumps(data, indent=2, default=json_default)


def have_matplotlib(announce: bool = False) -> bool:
    """Whether figures can be drawn; without matplotlib, ``announce`` prints the line that says so."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        if announce:
            print(NO_MATPLOTLIB)
        return False
    return True


def save_figures(folder: str | Path, figures: Iterable[tuple[str, Figure]]) -> list[Path]:
    """``folder/<stem>.png`` of each ``(stem, figure)``, in order (figures drawn one at a time when
    ``figures`` is a generator)."""
    from ptc_env.render import save_figure

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    return [save_figure(fig, folder / f"{stem}.png") for stem, fig in figures]


def write_report(
    out: str | Path,
    texts: Mapping[str, str],
    figures: Callable[[Path], list[Path]] | None = None,
    *,
    writer: str,
) -> list[Path]:
    """The report's files under ``out``, locked for ``writer`` while they are written: ``texts`` (a name
    relative to ``out``, its text), in order, then what ``figures(out)`` draws. Returns every path written."""
    out = Path(out)
    with out_lock(out, writer):
        files = []
        for name, text in texts.items():
            path = out / name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            files.append(path)
        if figures is not None:
            files += figures(out)
    return files
