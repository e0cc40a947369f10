"""The policies of ptc-env: the paper's TBG protocols, the literature comparators, learned policies,
and the yardsticks zero and random (:mod:`.references`).

``make_policy(name, env, **gains)`` builds any registered scripted policy; ``list_policies()`` names them.
"""

from __future__ import annotations

# Importing the modules registers their policies.
from . import (
    comparators,  # noqa: E402,F401
    protocols,  # noqa: E402,F401
    references,  # noqa: E402,F401
)
from .policy import Policy, PolicySpec
from .registry import POLICIES, list_policies, make_policy, register

__all__ = ["Policy", "PolicySpec", "POLICIES", "list_policies", "make_policy", "register"]
