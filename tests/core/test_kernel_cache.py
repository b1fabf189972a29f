"""numba's cache of a kernel follows the files it compiles in (components.core.kernel_cache).

Real processes and real files: a kernel module whose function returns a constant imported from
another module (numba freezes it into the machine code) is run, its dependency edited, and run
again, each run a fresh interpreter reading numba's cache from the kernel's ``__pycache__``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("numba")

ROOT = Path(__file__).resolve().parents[2]

KERNEL = """
import numba
from components.core import kernel_cache
from dep import K

def value():
    return K

kernel_cache.depend(__file__, DEP)
value = numba.njit(cache=True)(value)
"""

RUN = """
import json, kern
v = kern.value()
s = kern.value.stats
print(json.dumps({"value": v, "hits": sum(s.cache_hits.values()),
                  "misses": sum(s.cache_misses.values())}))
"""


def _run(folder: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": f"{folder}{os.pathsep}{ROOT}"}
    out = subprocess.run(
        [sys.executable, "-c", RUN], cwd=folder, env=env, capture_output=True, text=True,
        timeout=120, check=True,
    )  # fmt: skip
    return json.loads(out.stdout)


def test_a_kernel_compiles_anew_when_a_file_it_depends_on_changes(tmp_path):
    dep = tmp_path / "dep.py"
    dep.write_text("K = 1\n")
    (tmp_path / "kern.py").write_text(KERNEL.replace("DEP", repr(str(dep))))
    first = _run(tmp_path)
    assert first == {"value": 1, "hits": 0, "misses": 1}  # compiled, and cached
    assert _run(tmp_path) == {"value": 1, "hits": 1, "misses": 0}  # the same sources: loaded
    dep.write_text("K = 2\n")  # only the dependency changes; kern.py is as it was
    assert _run(tmp_path) == {"value": 2, "hits": 0, "misses": 1}
    assert _run(tmp_path) == {"value": 2, "hits": 1, "misses": 0}
