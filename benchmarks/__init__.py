"""Benchmarks of the source checkout: scripts that print figures and compare side by side.

Code that exists only to benchmark lives here, not in the installed library: the throughput
job and its cases (:mod:`benchmarks.throughput`, :mod:`benchmarks.throughput_cases`) and the
VMAS peer scenario (:mod:`benchmarks.vmas_formation`). ``fleet-env bench`` imports them only
when it runs, from a checkout (``python -m benchmarks.throughput`` does the same). The other
scripts here are thin entries to report jobs of :mod:`baselines.evaluation.reports`, with
``benchmarks/results`` as their output folder. Imports: :mod:`fleet_env` and :mod:`baselines`.
"""
