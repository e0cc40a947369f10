"""``name:key=value,key=value`` specs: the one parser behind scenario specs and scripted policy specs."""

from __future__ import annotations

from typing import Any

__all__ = ["parse_overrides"]


def parse_overrides(spec: str, what: str, key: str = "key") -> tuple[str, dict[str, Any]]:
    """``"ring:n_followers=200,initial_range=[-2,2]"`` -> ``("ring", {"n_followers": 200, "initial_range": [-2, 2]})``:
    values parsed as YAML, commas inside brackets kept; ``what`` and ``key`` name the spec and its keys in the error."""
    import yaml

    name, _, rest = str(spec).partition(":")
    out: dict[str, Any] = {}
    for item in filter(None, _split_top(rest)):
        k, eq, value = item.partition("=")
        if not eq or not k.strip():
            raise ValueError(f"{what} spec {spec!r}: expected {name}:{key}=value[,{key}=value...], got {item!r}")
        try:
            out[k.strip()] = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            problem = getattr(exc, "problem", None) or "not a value"
            raise ValueError(
                f"{what} spec {spec!r}: {key} {k.strip()}={value!r} is not a number, string or [list] ({problem})"
            ) from None
    return name, out


def _split_top(text: str) -> list[str]:
    """Split on commas outside brackets: ``a=1,b=[-2,2]`` -> ``["a=1", "b=[-2,2]"]``."""
    parts, depth, cur = [], 0, ""
    for ch in text:
        depth += ch in "[{("
        depth -= ch in "]})"
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    return parts + [cur]
