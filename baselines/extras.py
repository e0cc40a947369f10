"""Which extra of ``ptc-env`` provides an optional module: the one table behind every "pip install" hint.

The core install (numpy, scipy, gymnasium, pettingzoo, pyyaml) runs the simulator, every scripted policy and
the comparison; learning, figures, sweeps to DataFrames, clusters and the docs each come with an extra, and
a command that reaches one without it stops with one line naming the extra (:func:`missing_dependency`).
"""

from __future__ import annotations

__all__ = ["EXTRA_OF", "missing_dependency"]

#: top-level import name -> the extra of pyproject.toml that installs it
EXTRA_OF: dict[str, str] = {
    "matplotlib": "plots",
    "PIL": "plots",
    "torch": "rl",
    "stable_baselines3": "rl",
    "sb3_contrib": "rl",
    "pytest": "dev",
    "hypothesis": "dev",
    "networkx": "dev",
    "cloudpickle": "dev",
    "pandas": "sweep",
    "pyarrow": "sweep",
    "dask": "dask",
    "distributed": "dask",
    "ray": "rllib",
    "torchrl": "torchrl",
    "tensordict": "torchrl",
    "mkdocs": "docs",
}

#: optional modules that no extra installs: the package to install by name
_STANDALONE = {"tensorboard": "tensorboard"}


def missing_dependency(exc: ImportError) -> str | None:
    """One line naming what provides the module ``exc`` could not import, or None if it is not an optional
    dependency of ptc-env (a genuine import error of the user's own code, say, keeps its own message)."""
    name = (getattr(exc, "name", None) or "").split(".")[0]
    if name in EXTRA_OF:
        return f"this needs {name}, which is not installed: pip install 'ptc-env[{EXTRA_OF[name]}]'"
    if name in _STANDALONE:
        return f"this needs {name}, which is not installed: pip install {_STANDALONE[name]}"
    return None
