"""The versioned environment module, PettingZoo's convention: ``from ptc_env import ptc_consensus_v0``.

``ptc_consensus_v0.parallel_env(**config)``, ``ptc_consensus_v0.env(**config)`` (AEC, order-enforcing)
and ``ptc_consensus_v0.raw_env(**config)`` (AEC, unwrapped) build this version of the environment; a
change to its episode rules gets a new module (``ptc_consensus_v1``), so results name what they ran on.
"""

from __future__ import annotations

from . import env, parallel_env, raw_env

__all__ = ["env", "parallel_env", "raw_env"]
