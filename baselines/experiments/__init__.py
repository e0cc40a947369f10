"""Reproduction of the paper's Section 5 (Simulations): ``ptc-env reproduce --out DIR [--quick]``.

:func:`baselines.experiments.reproduce.reproduce` runs the experiments (a)-(f) described in
``docs/reproduction.md`` through the one runner :func:`baselines.compare.run_policy` and writes CSV,
Markdown and PNG files. Modules: :mod:`.runs` (run specs, the cached runner, the per-run metrics),
:mod:`.figures` (sliding surfaces and sweep figures), :mod:`.reproduce` (the experiments and the CLI).
Nothing heavy is imported here, so the CLI stays fast to start.
"""
