"""Reproduce the thesis's formation results; the job is :mod:`baselines.evaluation.reports.reproduction`
(also ``fleet-env reproduce``). Writes into ``benchmarks/results`` unless told otherwise::

    python benchmarks/reproduce_thesis.py                 # full run (about 10 min on 2 cores)
    python benchmarks/reproduce_thesis.py --quick --out /tmp/quick
"""

import sys
from pathlib import Path

from baselines.evaluation.reports.reproduction import JOB

if __name__ == "__main__":
    sys.exit(JOB.main(prog="python benchmarks/reproduce_thesis.py",
                      out=Path("benchmarks") / "results"))
