"""``name:key=value,key=value`` specs: the one parser behind scenario specs and scripted policy specs."""

from __future__ import annotations

from typing import Any

__all__ = ["parse_overrides", "parse_value"]


def parse_value(text: str) -> Any:
    """A value as a command line means it: a plain number is that number (YAML 1.1 would read ``1e-3`` as a
    string), anything else is parsed as YAML (``[1, 2]``, ``true``, ``tbg_linear``). Raises yaml.YAMLError."""
    import yaml

    t = text.strip()
    try:
        return int(t) if t.lstrip("+-").isdigit() else float(t)
    except ValueError:
        return yaml.safe_load(text)


def parse_overrides(spec: str, what: str, key: str = "key") -> tuple[str, dict[str, Any]]:
    """``"ring:n_followers=200,initial_range=[-2,2]"`` -> ``("ring", {"n_followers": 200, "initial_range": [-2, 2]})``:
    values parsed by :func:`parse_value`, commas inside brackets kept; a key given twice is refused; ``what``
    and ``key`` name the spec and its keys in the error."""
    import yaml

    name, _, rest = str(spec).partition(":")
    out: dict[str, Any] = {}
    for item in filter(None, _split_top(rest)):
        k, eq, value = item.partition("=")
        if not eq or not k.strip():
            raise ValueError(f"{what} spec {spec!r}: expected {name}:{key}=value[,{key}=value...], got {item!r}")
        if k.strip() in out:
            raise ValueError(f"{what} spec {spec!r}: {key} {k.strip()} is given twice; give it once")
        try:
            out[k.strip()] = parse_value(value)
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
