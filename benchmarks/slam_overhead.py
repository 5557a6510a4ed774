"""What the leader's EKF-SLAM costs the fleet env per episode; the job is
:mod:`baselines.evaluation.reports.slam_overhead` (also ``fleet-env slam-overhead``)::

    python benchmarks/slam_overhead.py                   # prints the table
    python benchmarks/slam_overhead.py --output benchmarks/results/slam_overhead.md
"""

import sys

from baselines.evaluation.reports.slam_overhead import JOB

if __name__ == "__main__":
    sys.exit(JOB.main(prog="python benchmarks/slam_overhead.py"))
