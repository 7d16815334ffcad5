"""Where the shipped data files are found: the robot model, the controller files, the demonstrations.

The top-level ``models/`` and ``controllers/`` folders of the source tree are the single source of
these files (the design card fixes them there). A wheel carries a copy made at build time
(``setup.py``'s ``build_py`` puts them under ``wbc_dmp/_data/<folder>/``), found here through
:mod:`importlib.resources`; an editable install or a source checkout has no ``_data`` and reads
the checkout's folders where they are. The packaged copy wins when both exist, so an installed
wheel never picks up an unrelated top-level ``models/`` next to it in ``site-packages``.

Files inside a zip (a wheel put on ``sys.path`` as it is) are extracted once to a temporary file
that lives until the interpreter exits, so every caller gets a real :class:`~pathlib.Path`
(the same one on every call).

A user's own files need none of this: every loader takes a path (``load_demo(path)``,
``load_tsid_config(path)``, ``load_robot_config(path)``, ``wbc-dmp run --demo FILE``).
"""

from __future__ import annotations

import atexit
import contextlib
import functools
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

__all__ = ["FOLDERS", "data_path", "data_files"]

#: The shipped data folders (top level of the source tree; ``wbc_dmp/_data/`` in a wheel).
FOLDERS = ("models", "controllers")

_CHECKOUT = Path(__file__).resolve().parent.parent
_extracted = contextlib.ExitStack()
atexit.register(_extracted.close)


def _folder(folder: str) -> Traversable:
    """The packaged ``_data/<folder>`` if this install has one, else the checkout's ``<folder>``."""
    if folder not in FOLDERS:
        raise ValueError(f"folder must be one of {FOLDERS}, got {folder!r}")
    packaged = resources.files(__package__) / "_data" / folder
    return packaged if packaged.is_dir() else _CHECKOUT / folder


def data_files(folder: str) -> list[str]:
    """Names of the files shipped in ``folder`` (``"models"`` or ``"controllers"``), sorted."""
    root = _folder(folder)
    if not root.is_dir():
        raise ValueError(
            f"folder: no shipped {folder!r} folder in this install (looked in "
            f"{resources.files(__package__) / '_data'} and {_CHECKOUT})"
        )
    return sorted(p.name for p in root.iterdir() if p.is_file())


@functools.cache
def data_path(folder: str, name: str) -> Path:
    """Path of a shipped file, e.g. ``data_path("models", "demo_reach_10s.csv")``.

    Parameters
    ----------
    folder : {"models", "controllers"}
    name : str
        File name inside the folder.

    Raises
    ------
    ValueError
        ``folder`` is not a shipped folder, or it holds no file ``name`` (the message lists
        the files it does hold).
    """
    entry = _folder(folder) / name
    if not entry.is_file():
        have = data_files(folder)
        raise ValueError(f"name: no shipped file {name!r} in {folder}/ (have: {', '.join(have)})")
    if isinstance(entry, Path):
        return entry
    return _extracted.enter_context(resources.as_file(entry))  # inside a zip: a temporary copy
