"""Another revision of this repository as a source tree, for the benches that run the code
before a change beside it (``bench_against.py``, ``bench_frame.py``)."""

from __future__ import annotations

import subprocess
from pathlib import Path


def unpack_revision(root: Path, rev: str, dest: str) -> str | None:
    """``git archive REV`` of the repository at ``root``, unpacked into ``dest``: None, or
    git's error."""
    archive = subprocess.run(["git", "-C", str(root), "archive", rev], capture_output=True)
    if archive.returncode != 0:
        return archive.stderr.decode().strip()
    subprocess.run(["tar", "-x", "-C", dest], input=archive.stdout, check=True)
    return None
