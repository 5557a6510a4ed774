"""The report jobs: ``fleet-env demo``, ``reproduce``, ``slam`` and ``slam-overhead``.

Each module declares one :class:`~baselines.jobs.Job` (``JOB``) and writes its tables and
figures from recorded episodes (:mod:`baselines.evaluation`). Imports: :mod:`fleet_env`,
:mod:`baselines.policies`, :mod:`baselines.evaluation` and :mod:`baselines.jobs`.
"""
