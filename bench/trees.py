"""Another revision of this repository as a source tree, for the benches that run the code
before a change beside it (``bench_against.py``, ``bench_frame.py``)."""

from __future__ import annotations

import contextlib
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def revision_tree(root: Path, rev: str, prog: str) -> Iterator[Path]:
    """``git archive REV`` of the repository at ``root``, unpacked into a temporary folder that
    lasts as long as the block. A revision git cannot archive ends the bench: ``prog``'s line
    with git's error, exit 2."""
    archive = subprocess.run(["git", "-C", str(root), "archive", rev], capture_output=True)
    if archive.returncode != 0:
        print(f"{prog}: --against {rev}: {archive.stderr.decode().strip()}")
        raise SystemExit(2)
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        yield Path(tmp)
