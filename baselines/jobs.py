"""Command-line jobs of the application layer: one parser definition, two ways to run it.

A :class:`Job` is a named command: a one-line summary, the ``--help`` text and examples, a
function that adds its arguments to a parser and a ``run(args) -> exit code`` function. The
``fleet-env`` command (:mod:`baselines.cli`) adds every job as a subcommand; the scripts under
``benchmarks/`` run one job on its own with :meth:`Job.main`, with their own default paths.

Bad arguments found after parsing (the configuration's own validation, a missing data set)
are raised as :class:`UsageError` and reported like argparse's errors: a usage line, a
one-line message naming the argument, exit code 2, no traceback. Every job's output location
(``--out`` folder, ``--output`` file) is checked before the job starts
(:func:`check_output_location`), so a long run never ends in a failed write.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import os
import sys
import tempfile
import textwrap
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any


class UsageError(Exception):
    """A bad argument: reported as ``PROG: error: MESSAGE`` with exit code 2."""


@dataclass(frozen=True)
class Job:
    """A command-line job.

    ``examples`` are lines of the ``--help`` epilog; ``{prog}`` in them is replaced by the
    program name the job runs under (``fleet-env demo``, ``benchmarks/...``).
    """

    name: str
    summary: str
    description: str
    examples: Sequence[str]
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]

    def epilog(self, prog: str) -> str:
        lines = [f"  {line.format(prog=prog)}" for line in self.examples]
        return "examples:\n" + "\n".join(lines) if lines else ""

    def configure(self, parser: argparse.ArgumentParser, **defaults: Any
                  ) -> argparse.ArgumentParser:
        """Add the job's arguments to ``parser``; ``defaults`` override argument defaults
        (e.g. the output folder of a ``benchmarks/`` script)."""
        # RawDescriptionHelpFormatter keeps the examples' lines; the prose is filled here
        parser.description = "\n\n".join(textwrap.fill(" ".join(part.split()), width=79)
                                          for part in self.description.split("\n\n"))
        parser.epilog = self.epilog(parser.prog)
        parser.formatter_class = argparse.RawDescriptionHelpFormatter
        self.add_arguments(parser)
        parser.set_defaults(**defaults, _job=self, _parser=parser)
        return parser

    def main(self, argv: Sequence[str] | None = None, *, prog: str | None = None,
             **defaults: Any) -> int:
        """Parse ``argv`` (default: ``sys.argv[1:]``) and run the job stand-alone."""
        parser = self.configure(argparse.ArgumentParser(prog=prog), **defaults)
        return execute(parser.parse_args(argv))


def execute(args: argparse.Namespace, *, debug: bool = False) -> int:
    """Run the job that parsed ``args``; a :class:`UsageError` exits 2 with its message
    (``debug``: raise it, with the traceback of the error behind it), Ctrl-C returns 130
    with one line."""
    try:
        for name, folder in OUTPUT_ARGUMENTS.items():
            if getattr(args, name, None) is not None:
                with usage_errors(f"--{name}"):
                    check_output_location(getattr(args, name), folder=folder)
        with closed_pipe_is_quiet():
            return args._job.run(args)
    except KeyboardInterrupt:
        # Ctrl-C: what was being written is already cleaned up (e.g. a partial video,
        # fleet_env.render.video); a line instead of a traceback, the shell's 128 + SIGINT
        if debug:
            raise
        print(f"\n{args._parser.prog}: interrupted", file=sys.stderr)
        return 130
    except UsageError as error:
        if debug:
            raise (error.__cause__ or error)
        args._parser.error(str(error))   # raises SystemExit(2)
        raise                            # unreachable; keeps type checkers content


#: The output options of the jobs: ``--out`` names a folder, ``--output`` a file.
OUTPUT_ARGUMENTS = {"out": True, "output": False}


def check_output_location(path: str | Path, *, folder: bool = True) -> Path:
    """Check that the job can write ``path`` before it starts; creates nothing.

    Parameters
    ----------
    path : the output folder (``folder=True``) or file (``folder=False``).
    folder : whether ``path`` is a folder to create (or reuse) or a file to write.

    Returns
    -------
    The path. Raises ``ValueError`` naming the problem: the path is an existing file (a
    folder is wanted) or folder (a file is wanted), it lies under a file, or the nearest
    existing folder above it cannot be written (probed with a temporary file, which also
    catches read-only file systems and root's bypass of permission bits).
    """
    path = Path(path)
    if folder and path.exists() and not path.is_dir():
        raise ValueError(f"{str(path)!r} is a file, not a folder")
    if not folder and path.is_dir():
        raise ValueError(f"{str(path)!r} is a folder, not a file")
    base = path if folder else path.parent
    existing = base.absolute()
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"{str(path)!r} lies under the file {str(existing)!r}")
    try:
        handle, probe = tempfile.mkstemp(dir=existing, prefix=".fleet-env-write-check-")
    except OSError as error:
        raise ValueError(f"cannot write {str(path)!r}: {existing} is not writable "
                         f"({error.strerror})") from None
    os.close(handle)
    os.unlink(probe)
    return path


@contextlib.contextmanager
def closed_pipe_is_quiet() -> Iterator[None]:
    """``fleet-env demo | head``: when the reader of stdout goes away, stop without a
    traceback (the recipe of the Python docs: point stdout at devnull, exit 1)."""
    try:
        yield
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        raise SystemExit(1) from None


@contextlib.contextmanager
def usage_errors(argument: str | None = None) -> Iterator[None]:
    """Turn the library's validation errors (``ValueError``/``TypeError`` raised while
    building a configuration or a policy from the arguments) into :class:`UsageError`."""
    try:
        yield
    except (ValueError, TypeError) as error:
        prefix = f"argument {argument}: " if argument else ""
        raise UsageError(f"{prefix}{error}") from error


# ---------------------------------------------------------------------- argument types
def int_at_least(low: int) -> Callable[[str], int]:
    """An argparse type: an int >= ``low`` (the message names the bound)."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value
    return parse


def positive_float(text: str) -> float:
    """An argparse type: a finite float > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def assignment(text: str) -> tuple[str, Any]:
    """An argparse type for ``--set FIELD=VALUE``: VALUE as a Python literal (``3``, ``1.5``,
    ``True``, ``(0, 90)``), else as a string (``--set scenario=static``)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected FIELD=VALUE, got {text!r}")
    try:
        parsed = ast.literal_eval(value.strip())
    except (ValueError, SyntaxError):
        parsed = value.strip()
    return key.strip(), parsed


def add_config_overrides(parser: argparse.ArgumentParser) -> None:
    """The ``--set FIELD=VALUE`` option (repeatable): any :class:`~fleet_env.config.FleetConfig`
    field, validated by the configuration itself."""
    parser.add_argument("--set", dest="overrides", action="append", type=assignment,
                        default=[], metavar="FIELD=VALUE",
                        help="override a FleetConfig field, e.g. --set hold_time=3 "
                             "(repeatable; see fleet_env/config.py)")


def progress_bar(iterable: Any = None, *, enabled: bool = True, **kwargs: Any):
    """A tqdm progress bar on stderr (a no-op pass-through when ``enabled`` is false)."""
    from tqdm.auto import tqdm  # lazy: the 'rl' extra
    return tqdm(iterable, disable=not enabled, dynamic_ncols=True, **kwargs)


def write_text(path: Path, text: str) -> Path:
    """Write a report to ``path``, creating its folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def print_written(paths: Sequence[Any], title: str = "wrote") -> None:
    """The closing lines of a job: every file it wrote, one per line."""
    print(f"{title}:")
    for path in paths:
        print(f"  {path}")


def add_output_argument(parser: argparse.ArgumentParser) -> None:
    """``--output FILE``: a benchmark script's optional copy of its printed report."""
    parser.add_argument("--output", type=Path, help="also write the report to this file")


def emit_report(text: str, output: Path | None) -> int:
    """Print a benchmark's report and write it to ``output`` if given; exit status 0."""
    print(text, end="")
    if output is not None:
        print_written([write_text(output, text)])
    return 0
