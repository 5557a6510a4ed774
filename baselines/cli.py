"""The ``fleet-env`` command: one thin dispatcher over the application's jobs.

Every subcommand is a :class:`~baselines.jobs.Job` declared beside the code it runs
(``demo``, ``reproduce``, ``slam`` and ``slam-overhead`` in :mod:`baselines.evaluation.reports`,
``evaluate`` in :mod:`baselines.evaluation.harness`, ``train`` in
:mod:`baselines.training.stable_baselines`, ``data`` in :mod:`baselines.data`, ``warmup`` in
:mod:`baselines.warmup`); the job modules are imported only when their
subcommand runs, so ``fleet-env --help`` stays quick and ``fleet-env demo`` never loads
Stable-Baselines3. ``bench`` measures the source checkout: its code lives in the repository's
``benchmarks/`` package (peer scenarios, throughput cases) and is not part of the installed
library. Installed as a console script (``pyproject.toml``); also ``python -m baselines.cli``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path

from baselines.jobs import Job, execute

PROG = "fleet-env"
# subcommand -> the module that declares its JOB (the job's summary is its --help line)
COMMANDS: dict[str, str] = {
    "demo": "baselines.evaluation.reports.demo",
    "evaluate": "baselines.evaluation.harness",
    "train": "baselines.training.stable_baselines",
    "reproduce": "baselines.evaluation.reports.reproduction",
    "bench": "benchmarks.throughput",
    "slam": "baselines.evaluation.reports.victoria_park_report",
    "slam-overhead": "baselines.evaluation.reports.slam_overhead",
    "data": "baselines.data",
    "warmup": "baselines.warmup",
}
EXAMPLES = """\
examples:
  fleet-env demo                          # thesis S2, n = 3, every controller -> out/demo
  fleet-env demo --scenario thesis_s1 -n 4 --dynamics unknown --controller nn_adaptive
  fleet-env evaluate --policy pf_fbl --policy nn_adaptive --seeds 5 --out out/eval
  fleet-env train --out out/ppo --timesteps 200000
  fleet-env reproduce --quick             # thesis tables and figures -> out/reproduce
  fleet-env bench --quick                 # step throughput against mpe2 and VMAS
  fleet-env slam --duration 120           # EKF-SLAM on the Victoria Park data set
  fleet-env data fetch victoria_park      # download it into the user cache
  fleet-env warmup                        # compile the kernels now (make setup does)

Run 'fleet-env COMMAND --help' for the options of a command."""
CHECKOUT = Path(__file__).resolve().parents[1]   # the repository, for an editable install


def _version() -> str:
    try:
        return metadata.version("fleet-env")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the examples' lines; room for the longest command name beside its summary."""

    def __init__(self, prog: str) -> None:
        super().__init__(prog, max_help_position=30)


def load_job(name: str) -> Job | None:
    """The :class:`Job` of subcommand ``name`` (imports its module); ``None`` for ``bench``
    where no source checkout with its ``benchmarks/`` package is beside this installation."""
    module = COMMANDS[name]
    if module.startswith("benchmarks."):
        if not (CHECKOUT / "benchmarks" / "__init__.py").is_file():
            return None
        if str(CHECKOUT) not in sys.path:
            sys.path.append(str(CHECKOUT))
    return importlib.import_module(module).JOB


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one subparser per command."""
    parser = argparse.ArgumentParser(
        prog=PROG, formatter_class=_Formatter, epilog=EXAMPLES,
        description="Leader-follower formation control with EKF-SLAM as a multi-agent RL\n"
                    "environment: run the thesis's reference controllers, evaluate and train\n"
                    "policies, reproduce the thesis, benchmark.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    parser.add_argument("--debug", action="store_true",
                        help="show the traceback of an argument error instead of a one-line "
                             "message")
    commands = parser.add_subparsers(title="commands", metavar="COMMAND", dest="command",
                                     required=True)
    for name in COMMANDS:
        job = load_job(name)
        if job is None:
            commands.add_parser(name, help="(needs a source checkout: its benchmarks/ "
                                           "package is not installed)")
            continue
        job.configure(commands.add_parser(name, help=job.summary))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not hasattr(args, "_job"):
        print(f"{PROG} {args.command}: error: the benchmarks measure a source checkout and "
              f"none is beside this installation ({CHECKOUT})", file=sys.stderr)
        return 2
    return execute(args, debug=args.debug)


if __name__ == "__main__":
    sys.exit(main())
