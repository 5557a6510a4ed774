"""``fleet-env data``: list, fetch and locate the data sets of :mod:`fleet_env.datasets`.

Usage::

    fleet-env data list                       # every data set, its size and where it is
    fleet-env data fetch victoria_park        # download into the user cache, hashes checked
    fleet-env data path victoria_park         # print its folder (exit 2 if it is nowhere)
"""

from __future__ import annotations

import argparse
import sys

from baselines.jobs import Job, UsageError
from fleet_env import datasets


def add_arguments(parser: argparse.ArgumentParser) -> None:
    actions = parser.add_subparsers(title="actions", dest="action", metavar="ACTION",
                                    required=True)
    actions.add_parser("list", help="every data set, its size and where it is found")
    fetch = actions.add_parser("fetch", help="download a data set (unless it is found), "
                                             "checking every file's SHA-256")
    fetch.add_argument("name", choices=sorted(datasets.DATASETS), metavar="NAME",
                       help="data set: " + ", ".join(sorted(datasets.DATASETS)))
    fetch.add_argument("--mirror", default=None, metavar="URL",
                       help=f"download from URL/NAME/FILE instead of the original sources "
                            f"(default: ${datasets.DATA_URL_ENV} if set)")
    fetch.add_argument("--no-progress", action="store_true", help="no progress bars")
    path = actions.add_parser("path", help="print the folder of a data set")
    path.add_argument("name", choices=sorted(datasets.DATASETS), metavar="NAME",
                      help="data set: " + ", ".join(sorted(datasets.DATASETS)))


def listing() -> str:
    """One line per data set: name, files, size, folder (or how to get it), summary."""
    lines = []
    for dataset in datasets.DATASETS.values():
        found = datasets.find(dataset.name)
        where = str(found) if found is not None else (
            f"not found (fleet-env data fetch {dataset.name})")
        lines.append(f"{dataset.name}: {len(dataset.files)} files, "
                     f"{dataset.size / 1e6:.1f} MB, {where}\n  {dataset.summary}")
    lines.append(f"looked in: {', '.join(str(p) for p in datasets.search_path())}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    try:
        if args.action == "list":
            print(listing())
        elif args.action == "fetch":
            print(datasets.fetch(args.name, base_url=args.mirror,
                                 progress=not args.no_progress))
        else:
            print(datasets.dataset_dir(args.name))
    except (datasets.DatasetNotFoundError, ValueError) as error:
        raise UsageError(str(error)) from error
    return 0


JOB = Job(
    name="data",
    summary="list, fetch and locate the data sets (Victoria Park)",
    description="The data sets the SLAM benchmarks read. A data set is looked for in "
                f"${datasets.DATA_DIR_ENV} when set (then only there), else in ../shared/data "
                "beside a source checkout, else in the user cache, where 'fetch' downloads "
                "it from the public repositories it was copied from and checks every file's "
                "SHA-256.",
    examples=["{prog} list",
              "{prog} fetch victoria_park",
              "{prog} path victoria_park"],
    add_arguments=add_arguments, run=run)


if __name__ == "__main__":
    sys.exit(JOB.main(prog="python -m baselines.data"))
