"""The ``fleet-env`` command: the application's jobs as subcommands.

``demo``, ``reproduce``, ``bench``, ``slam`` and ``slam-overhead`` are :class:`~baselines.jobs.Job`
s (their parsers are built here); ``evaluate`` and ``train`` hand their arguments to
``baselines.evaluation.main`` and ``baselines.training.main`` unchanged (their ``--help`` is
theirs). Installed as a console script (``pyproject.toml``); also ``python -m baselines.cli``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from importlib import metadata

from baselines import demo, reproduction, slam_overhead, throughput, victoria_park_report
from baselines.jobs import Job, closed_pipe_is_quiet, execute

PROG = "fleet-env"
JOBS: tuple[Job, ...] = (demo.JOB, reproduction.JOB, throughput.JOB, victoria_park_report.JOB,
                         slam_overhead.JOB)
# subcommand -> (module whose main(argv) runs it, one-line summary)
FORWARDED = {
    "evaluate": ("baselines.evaluation",
                 "compare policies paired over fixed seeds: tables, figures"),
    "train": ("baselines.training",
              "train PPO or SAC (Stable-Baselines3) on the fleet task"),
}
ORDER = ("demo", "evaluate", "train", "reproduce", "bench", "slam", "slam-overhead")
EXAMPLES = """\
examples:
  fleet-env demo                          # thesis S2, n = 3, every controller -> out/demo
  fleet-env demo --scenario thesis_s1 -n 4 --dynamics unknown --controller nn_adaptive
  fleet-env evaluate --policy pf_fbl --policy nn_adaptive --seeds 5 --out out/eval
  fleet-env train --out out/ppo --timesteps 200000
  fleet-env reproduce --quick             # thesis tables and figures -> out/reproduce
  fleet-env bench --quick                 # step throughput against mpe2 and VMAS
  fleet-env slam --duration 120           # EKF-SLAM on the Victoria Park data set

Run 'fleet-env COMMAND --help' for the options of a command."""


def _version() -> str:
    try:
        return metadata.version("fleet-env")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


class _Formatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the examples' lines; room for the longest command name beside its summary."""

    def __init__(self, prog: str) -> None:
        super().__init__(prog, max_help_position=30)


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one subparser per command."""
    parser = argparse.ArgumentParser(
        prog=PROG, formatter_class=_Formatter, epilog=EXAMPLES,
        description="Leader-follower formation control with EKF-SLAM as a multi-agent RL\n"
                    "environment: run the thesis's reference controllers, evaluate and train\n"
                    "policies, reproduce the thesis, benchmark.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    parser.add_argument("--debug", action="store_true",
                        help="evaluate, train: show the traceback of an argument error instead "
                             "of a one-line message")
    commands = parser.add_subparsers(title="commands", metavar="COMMAND", dest="command",
                                     required=True)
    jobs = {job.name: job for job in JOBS}
    for name in ORDER:
        if name in jobs:
            jobs[name].configure(commands.add_parser(name, help=jobs[name].summary))
            continue
        module, summary = FORWARDED[name]
        forward = commands.add_parser(name, help=summary, add_help=False,
                                      description=f"{summary} (the options of {module})")
        forward.set_defaults(_forward=module, _parser=forward)
    return parser


def _run_forwarded(args: argparse.Namespace, argv: list[str]) -> int:
    module = args._forward
    if {"-h", "--help"} & set(argv):
        print(f"{PROG} {args.command} runs {module}; its options:\n")
    try:
        with closed_pipe_is_quiet():
            return importlib.import_module(module).main(argv)
    except (ValueError, TypeError) as error:    # the library's validation of an argument
        if args.debug:
            raise
        print(f"{PROG} {args.command}: error: {error}\n"
              f"({PROG} --debug {args.command} ... shows the traceback)", file=sys.stderr)
        return 2


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if getattr(args, "_forward", None):
        return _run_forwarded(args, extra)
    if extra:
        args._parser.error(f"unrecognized arguments: {' '.join(extra)}")
    return execute(args)


if __name__ == "__main__":
    sys.exit(main())
