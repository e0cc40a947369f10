"""Validators for configuration values: one small function per kind of check.

Each returns the value converted to its canonical type (``int``, ``float``, ``bool``, a read-only
float array ...) or raises with a message that names the parameter and says what is allowed::

    order must be an integer >= 1 and <= 20; got 200

A value of the wrong type raises :class:`ConfigTypeError`, which is both a ``TypeError`` and a
``ValueError`` (so ``except ValueError`` around a configuration still catches every bad input); a
value of the right type outside its range raises ``ValueError``.

The rules shared by every numeric check:

* ``bool`` and ``np.bool_`` are never numbers (``order=True`` is rejected, not read as 1);
* numpy integer and floating scalars are numbers (``t_f=np.int64(5)`` is 5.0);
* strings, ``None`` (unless allowed), lists and arrays are not numbers.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

__all__ = [
    "ACTION_MODES",
    "INTEGRATORS",
    "MAX_COMM_DELAY",
    "MAX_ENVS",
    "MAX_FOLLOWERS",
    "MAX_ORDER",
    "MAX_SUBSTEPS",
    "ConfigTypeError",
    "check_action_bound",
    "check_action_mode",
    "check_comm_delay",
    "check_comm_dropout",
    "check_integrator",
    "check_order",
    "check_substeps",
    "GIB",
    "check_array",
    "check_bool",
    "check_buffer_size",
    "check_callable",
    "check_choice",
    "check_int",
    "check_names",
    "check_output",
    "check_range",
    "check_real",
    "check_vector",
    "describe",
]

GIB = 1024**3

# The ranges of the fields that had none (the EnvConfig docstring gives the reasons).
MAX_FOLLOWERS = 1_000_000
MAX_ORDER = 20
MAX_SUBSTEPS = 10_000
MAX_COMM_DELAY = 10_000
MAX_ENVS = 10_000_000
INTEGRATORS = ("euler", "rk4", "exact")
ACTION_MODES = ("v", "u")
INPUT_HOLDS = ("v", "u")
# A measurement noise beyond 1e6 (the default divergence bound) measures nothing.
MAX_MEASUREMENT_NOISE = 1e6


class ConfigTypeError(TypeError, ValueError):
    """A configuration value of the wrong type (a ``TypeError`` that ``except ValueError`` also catches)."""


def describe(value: Any, limit: int = 80) -> str:
    """``repr(value)`` cut to ``limit`` characters; arrays are described by shape and dtype."""
    if isinstance(value, np.ndarray) and value.ndim > 0:
        return f"an array of shape {value.shape} and dtype {value.dtype}"
    try:
        text = repr(value)
    except Exception:  # pragma: no cover - a repr that raises
        text = f"<{type(value).__name__}>"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _fail(name: str, allowed: str, value: Any, kind: type[Exception] = ValueError) -> Exception:
    return kind(f"{name} must be {allowed}; got {describe(value)}")


def _is_bool(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_))


def _number(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


def _bounds_text(lo: float | None, hi: float | None, lo_open: bool = False, hi_open: bool = False) -> str:
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {_number(lo)}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {_number(hi)}")
    return " and ".join(parts)


def check_int(
    name: str, value: Any, lo: int | None = None, hi: int | None = None, *, allow_none: bool = False
) -> int | None:
    """An integer (Python or numpy, not bool) in ``[lo, hi]``, returned as ``int``; None if ``allow_none``."""
    bounds = _bounds_text(lo, hi)
    allowed = ("None or " if allow_none else "") + "an integer" + (f" {bounds}" if bounds else "")
    if value is None and allow_none:
        return None
    if _is_bool(value) or not isinstance(value, (numbers.Integral, np.integer)):
        raise _fail(name, allowed, value, ConfigTypeError)
    out = int(value)
    if (lo is not None and out < lo) or (hi is not None and out > hi):
        raise _fail(name, allowed, value)
    return out


def check_real(
    name: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    finite: bool = True,
    allow_none: bool = False,
    allowed: str | None = None,
) -> float | None:
    """A real number (int, float or numpy scalar, not bool) in the range, returned as ``float``.

    ``lo_open`` / ``hi_open`` exclude the bound itself; ``finite=False`` admits +-inf (never NaN) where
    the range allows it. ``allowed`` replaces the generated description in the message.
    """
    if allowed is None:
        bounds = _bounds_text(lo, hi, lo_open, hi_open)
        allowed = ("None or " if allow_none else "") + ("a finite number" if finite else "a number (not NaN)")
        allowed += f" {bounds}" if bounds else ""
    if value is None and allow_none:
        return None
    if _is_bool(value) or not isinstance(value, (numbers.Real, np.integer, np.floating)):
        raise _fail(name, allowed, value, ConfigTypeError)
    try:
        out = float(value)
    except OverflowError:  # an int beyond the float range
        raise _fail(name, allowed, value) from None
    if np.isnan(out) or (finite and not np.isfinite(out)):
        raise _fail(name, allowed, value)
    if lo is not None and (out < lo or (lo_open and out == lo)):
        raise _fail(name, allowed, value)
    if hi is not None and (out > hi or (hi_open and out == hi)):
        raise _fail(name, allowed, value)
    return out


def check_bool(name: str, value: Any) -> bool:
    """``True`` or ``False`` (``np.bool_`` included); strings, numbers and None are rejected."""
    if not _is_bool(value):
        raise _fail(name, "True or False", value, ConfigTypeError)
    return bool(value)


def check_choice(name: str, value: Any, choices: Iterable[Any]) -> Any:
    """One of ``choices``. Strings match strings (``np.str_`` included); anything else must be the choice
    itself or of its exact type, so ``True`` is never ``1`` and an array never raises on comparison."""
    choices = tuple(choices)
    allowed = "one of " + ", ".join(repr(c) for c in choices)
    for choice in choices:
        if value is choice:
            return choice
        if isinstance(choice, str) and isinstance(value, str) and value == choice:
            return choice
        if not isinstance(choice, str) and type(value) is type(choice) and value == choice:
            return choice
    kind = ValueError if any(isinstance(value, type(c)) for c in choices) else ConfigTypeError
    raise _fail(name, allowed, value, kind)


def check_range(name: str, value: Any) -> tuple[float, float]:
    """A pair ``(low, high)`` of finite numbers with ``low < high`` whose width ``high - low`` is finite."""
    allowed = "a pair (low, high) of finite numbers with low < high"
    if isinstance(value, np.ndarray):
        if value.ndim != 1:
            raise _fail(name, allowed, value, ConfigTypeError)
        value = value.tolist()
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
        raise _fail(name, allowed, value, ConfigTypeError)
    if len(value) != 2:
        raise _fail(name, allowed, value)
    lo = check_real(f"{name}[0]", value[0])
    hi = check_real(f"{name}[1]", value[1])
    if not lo < hi:
        raise _fail(name, allowed, value)
    with np.errstate(over="ignore"):
        width = np.float64(hi) - np.float64(lo)
    if not np.isfinite(width):
        raise _fail(name, f"{allowed} and a finite width high - low", value)
    return lo, hi


def check_array(name: str, value: Any, shape: tuple[int, ...], *, finite: bool = True) -> np.ndarray:
    """A real array of exactly ``shape`` (finite if asked), returned as a read-only float64 copy.

    Integer and floating arrays and nested sequences of numbers qualify; booleans, strings, objects
    and ragged nestings do not.
    """
    allowed = f"a {'finite ' if finite else ''}real array of shape {shape}"
    if isinstance(value, (str, bytes)) or value is None or _is_bool(value):
        raise _fail(name, allowed, value, ConfigTypeError)
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError, OverflowError):
        raise _fail(name, allowed, value, ConfigTypeError) from None
    if raw.dtype.kind not in "iuf":
        raise _fail(name, allowed, value, ConfigTypeError)
    arr = np.array(raw, dtype=np.float64, copy=True)
    if arr.shape != tuple(shape):
        raise ValueError(f"{name} must be {allowed}; got shape {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {allowed}; it has non-finite entries")
    arr.setflags(write=False)
    return arr


def check_vector(name: str, value: Any, length: int, *, finite: bool = True) -> np.ndarray:
    """A real vector of ``length`` entries (a read-only float64 copy)."""
    return check_array(name, value, (length,), finite=finite)


def check_names(name: str, value: Any, *, example: str = "") -> tuple[str, ...]:
    """A sequence (list, tuple, array) of strings, returned as a tuple; a bare string is rejected."""
    allowed = "a sequence of names" + (f" such as {example}" if example else "")
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise _fail(name, allowed, value, ConfigTypeError)
    items = tuple(value.tolist() if isinstance(value, np.ndarray) else value)
    bad = [item for item in items if not isinstance(item, str)]
    if bad:
        raise _fail(name, allowed, value, ConfigTypeError)
    return items


def check_output(name: str, value: Any, shape: tuple[int, ...], *, signature: str) -> np.ndarray:
    """What a user callable returned on a probe call: real, broadcastable to ``shape`` and finite."""
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=np.float64), shape)
    except (TypeError, ValueError, OverflowError) as exc:
        got = describe(value) if isinstance(value, (str, bytes)) or value is None else f"shape {np.shape(value)}"
        raise ValueError(
            f"{name} must be {signature}; on a probe call it returned {got}, not broadcastable to {shape}"
        ) from exc
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must return finite values ({signature}); on a probe call it returned non-finite ones")
    return arr


def check_callable(
    name: str,
    fn: Any,
    probe: Callable[[Callable[..., Any]], Any],
    shape: tuple[int, ...],
    *,
    signature: str,
) -> Callable[..., Any]:
    """A callable whose result on one probe call, ``probe(fn)``, is finite and broadcasts to ``shape``.

    ``signature`` says what ``fn`` should be (``"a callable u_l(t): times (B,) -> inputs (B,)"``) and appears
    in every message. An exception raised by ``fn`` on the probe is re-raised as ``ValueError`` naming ``name``.
    """
    if not callable(fn):
        raise _fail(name, signature, fn, ConfigTypeError)
    try:
        out = probe(fn)
    except Exception as exc:
        raise ValueError(f"{name} ({signature}) raised {type(exc).__name__} on a probe call: {exc}") from exc
    check_output(name, out, shape, signature=signature)
    return fn


def check_buffer_size(name: str, n_bytes: int, limit: int = GIB, *, what: str = "") -> None:
    """Reject a configuration whose buffer ``n_bytes`` would exceed ``limit`` bytes (default 1 GiB)."""
    if n_bytes > limit:
        raise ValueError(
            f"{name} is too large: {what or 'its buffer'} would need {n_bytes / GIB:.3g} GiB "
            f"(more than the {limit / GIB:.3g} GiB allowed)"
        )


# ------------------------------------------------------------------ fields shared by EnvConfig and BatchSim
# One validator per field: the configuration's rules and the simulator's constructor both call these.
def check_order(value: Any) -> int:
    return check_int("order", value, 1, MAX_ORDER)


def check_substeps(value: Any) -> int:
    return check_int("substeps", value, 1, MAX_SUBSTEPS)


def check_comm_delay(value: Any) -> int:
    return check_int("comm_delay", value, 0, MAX_COMM_DELAY)


def check_comm_dropout(value: Any) -> float:
    """The probability that a link loses its message at a control step: a number in [0, 1)."""
    p = check_real(
        "comm_dropout", value, 0.0, 1.0, hi_open=True, allowed="a probability in [0, 1) (a number >= 0 and < 1)"
    )
    return p + 0.0  # -0.0 is 0.0


def check_comm_recovery(value: Any) -> float | None:
    """The probability that a link that lost the last message delivers the next: None or a number in (0, 1]."""
    return check_real(
        "comm_recovery", value, 0.0, 1.0, lo_open=True, allow_none=True,
        allowed="None (independent losses) or a probability in (0, 1] (a number > 0 and <= 1)",
    )  # fmt: skip


def check_input_hold(value: Any) -> str:
    return check_choice("input_hold", value, INPUT_HOLDS)


def check_measurement_noise(value: Any) -> float:
    """The standard deviation of the measurement noise: a finite number in [0, MAX_MEASUREMENT_NOISE]."""
    sigma = check_real(
        "measurement_noise", value, 0.0, MAX_MEASUREMENT_NOISE,
        allowed=f"a standard deviation in [0, {MAX_MEASUREMENT_NOISE:g}] (0: exact measurements)",
    )  # fmt: skip
    return sigma + 0.0


def check_integrator(value: Any) -> str:
    return check_choice("integrator", value, INTEGRATORS)


def check_action_mode(value: Any) -> str:
    return check_choice("action_mode", value, ACTION_MODES)


def check_action_bound(value: Any) -> float:
    return check_real(
        "action_bound", value, 0.0, lo_open=True, finite=False, allowed="a number > 0 (inf: no saturation)"
    )
