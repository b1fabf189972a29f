"""Where the deploy package's data files are: profiles, roles, tuning files, zenoh and Foxglove
configurations (and formation files where a checkout has them).

They are package data (``[tool.setuptools.package-data]`` in pyproject.toml), found through
:mod:`importlib.resources`, so an installed wheel reads them as a checkout does. Paths that a
profile names relative to the repository (``vars_from = ["deploy/config/emulated.toml"]``, the
``{root}`` variable of ``"{root}/deploy/config/..."``) are relative to :data:`ROOT`, the folder
that holds the ``deploy`` package: the repository in a checkout, ``site-packages`` in an
install. Nothing is ever written here: runs write into the current directory or a given path.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def _package_dir() -> Path:
    """The ``deploy`` package's folder; pip installs a wheel unpacked, so it is a real folder
    (this project's choice: no zip installs, whose data ``importlib.resources.as_file`` would
    have to copy out for every run)."""
    pkg = files("deploy")
    if not isinstance(pkg, Path):
        raise ImportError(f"the deploy package must be installed as files, not {pkg!r}")
    return pkg


#: The ``deploy`` package's folder.
DEPLOY = _package_dir()
#: The folder holding ``deploy``: repository-relative data paths resolve against it.
ROOT = DEPLOY.parent
PROFILE_DIR = DEPLOY / "profiles"
CONFIG_DIR = DEPLOY / "config"
#: The roles: each process the profiles run, declared once (``[role.<name>]`` tables).
ROLES_PATH = DEPLOY / "roles.toml"


def data_path(relative: str | Path) -> Path:
    """A repository-relative data path (``deploy/config/emulated.toml``) as a path in the
    installed package; an absolute path is returned unchanged."""
    return ROOT / relative
