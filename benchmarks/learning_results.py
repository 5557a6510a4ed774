"""Reproduce ``benchmarks/results/learning``; the job is :mod:`baselines.training.learning_study`.
Writes into ``benchmarks/results/learning`` unless told otherwise::

    python benchmarks/learning_results.py                  # train 6 runs (about 6 x 5 min)
    python benchmarks/learning_results.py --skip-training  # evaluate the committed bundles
"""

import sys
from pathlib import Path

from baselines.training.learning_study import main

if __name__ == "__main__":
    sys.exit(main(prog="python benchmarks/learning_results.py",
                  default_out=str(Path("benchmarks") / "results" / "learning")))
