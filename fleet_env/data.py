"""Location of the shared data sets (``../shared/data`` next to the repository).

The folder is found relative to the repository root, never by an absolute path of one
machine. Set ``FLEET_ENV_DATA_DIR`` to point somewhere else.
"""

from __future__ import annotations

import os
from pathlib import Path

DATA_DIR_ENV = "FLEET_ENV_DATA_DIR"


def shared_data_dir() -> Path:
    """Return the shared data folder (it may not exist on this machine)."""
    override = os.environ.get(DATA_DIR_ENV)
    if override:
        return Path(override).expanduser()
    repo_root = Path(__file__).resolve().parent.parent
    return repo_root.parent / "shared" / "data"


def dataset_dir(name: str) -> Path:
    """Return ``shared_data_dir() / name``; raise ``FileNotFoundError`` naming the fix if absent."""
    path = shared_data_dir() / name
    if not path.is_dir():
        raise FileNotFoundError(
            f"data set {name!r} not found at {path}; set {DATA_DIR_ENV} to the folder that holds it"
        )
    return path
