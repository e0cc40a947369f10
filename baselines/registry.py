"""Names of the scripted policies: ``make_policy(name, env, **gains)``, ``list_policies()`` and the spec
``name:gain=value,...`` (:func:`parse_policy_spec`) that the command line and the harness accept."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from ._overrides import parse_overrides
from .policy import Policy

__all__ = ["register", "make_policy", "list_policies", "fields_for", "parse_policy_spec", "POLICIES"]

POLICIES: dict[str, type[Policy]] = {}
P = TypeVar("P", bound=type[Policy])


def register(name: str) -> Callable[[P], P]:
    """Class decorator: make a policy available under ``name``."""

    def deco(cls: P) -> P:
        if name in POLICIES:
            raise ValueError(f"policy name {name!r} is already registered")
        cls.name = name
        POLICIES[name] = cls
        return cls

    return deco


def make_policy(name: str, env: Any, **gains: Any) -> Policy:
    """The policy ``name`` built from ``env``'s public description, with ``gains`` overriding its defaults."""
    if name not in POLICIES:
        raise ValueError(f"unknown policy {name!r}; choose from {list_policies()}")
    return POLICIES[name](env, **gains)


def list_policies() -> list[str]:
    return list(POLICIES)


def parse_policy_spec(spec: str) -> tuple[str, dict[str, Any]] | None:
    """``"tbg_sampled_delay:min_horizon=50"`` -> ``("tbg_sampled_delay", {"min_horizon": 50})`` (values parsed
    as YAML); a bare registered name gets no gains; None when ``spec`` names no registered policy (a path)."""
    if str(spec).partition(":")[0] not in POLICIES:
        return None
    return parse_overrides(str(spec), "policy", key="gain")


def fields_for(names: list[str] | tuple[str, ...], base: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """The default observation fields plus every opt-in field the named policies require."""
    from ptc_env.observations import DEFAULT_FIELDS

    fields = list(DEFAULT_FIELDS if base is None else base)
    for name in names:
        if name not in POLICIES:
            raise ValueError(f"unknown policy {name!r}; choose from {list_policies()}")
        fields += [f for f in POLICIES[name].required_fields if f not in fields]
    return tuple(fields)
