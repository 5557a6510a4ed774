"""Evaluation: batched episodes, the SPEC §7.3 metrics, paired comparisons and the reports.

* :mod:`~baselines.evaluation.rollout`: many seeds of one configuration in one batched
  simulator, recorded step by step into one :class:`fleet_env.recording.EpisodeRecord`;
* :mod:`~baselines.evaluation.metrics`: the SPEC §7.3 metrics of recorded episodes and
  their intervals;
* :mod:`~baselines.evaluation.catalog`: how each metric is labelled, scaled and printed,
  and the one table builder and CSV writer every report uses;
* :mod:`~baselines.evaluation.harness`: :func:`evaluate` (any policies, paired over fixed
  seeds), its tables and figures, the ``fleet-env evaluate`` job;
* :mod:`~baselines.evaluation.reports`: the jobs that write the project's reports (the demo,
  the thesis reproduction, Victoria Park, the SLAM overhead).

Imports: :mod:`fleet_env`, :mod:`baselines.policies` and :mod:`baselines.jobs`; never
:mod:`baselines.training`.
"""
