"""Victoria Park benchmark (EKF-SLAM over the real data set, scored against GPS); the job is
:mod:`baselines.evaluation.reports.victoria_park_report` (also ``fleet-env slam``). Writes the report and the
map figure into ``benchmarks/results`` unless told otherwise::

    python benchmarks/victoria_park.py                 # print, write the report and the map figure
    python benchmarks/victoria_park.py --trajectory traj.csv  # also t,x,y of the laser point
    python benchmarks/victoria_park.py --sensitivity   # also re-run the sensitivity table
"""

import sys
from pathlib import Path

from baselines.evaluation.reports.victoria_park_report import JOB

if __name__ == "__main__":
    sys.exit(JOB.main(prog="python benchmarks/victoria_park.py",
                      out=Path("benchmarks") / "results"))
