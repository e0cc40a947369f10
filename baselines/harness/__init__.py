"""The harness: runs policies through the simulator and writes what it measured.

* :mod:`.compare`: the one runner :func:`~.compare.run_policy` and ``compare()`` (every scripted policy
  on one scenario, the main job);
* :mod:`.scoring`: the metrics row of one episode, on the objective a policy is judged on, that every
  table is made of;
* :mod:`.specs`: what a policy spec names (a registered name with gains, a run folder, a folder of runs,
  a controller of your own): its policy, observation fields, label and kind of row;
* :mod:`.evaluate`: scripted, reference and learned policies on the same seeded episodes;
* :mod:`.sweep`: grids of plain configurations, one metrics row per episode, on any executor;
* :mod:`.reproduce`, :mod:`.reproduction_runs`, :mod:`.figures`: the paper's Section 5 (experiments, the cached
  runner and per-run metrics, the figures ``ptc_env.render`` does not draw);
* :mod:`.pages`: the documentation site's generated pages, one per task and the results page, from the
  tasks and the shipped benchmark files (``python -m baselines.harness.pages``);
* :mod:`.report`: results folders: the non-empty-output rule, and the one writer of a report's tables,
  data and figures;
* :mod:`.io`: the one CSV writer.

Layering: the harness imports the policies, ``baselines.rl`` and ``ptc_env``; nothing below imports it,
and it does not import the CLI. Nothing heavy is imported here.
"""
