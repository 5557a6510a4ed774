"""Throughput of fleet_env against mpe2 and VMAS; the job is :mod:`baselines.throughput`
(also ``fleet-env bench``)::

    python benchmarks/throughput.py                 # full grid, prints the tables
    python benchmarks/throughput.py --quick         # CI smoke: a few small cases, two rounds
    python benchmarks/throughput.py --output benchmarks/results/throughput.md
"""

import sys

from baselines.throughput import JOB

if __name__ == "__main__":
    sys.exit(JOB.main(prog="python benchmarks/throughput.py"))
