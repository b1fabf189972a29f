"""Helpers for the deploy tests: dummy child programs and pid checks."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from deploy.profile import ProcessSpec, ResolvedProcess

PY = sys.executable


def pid_alive(pid: int) -> bool:
    """True if ``pid`` exists and is not a zombie."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def dummy(name: str, code: str, **spec: object) -> ResolvedProcess:
    """A supervised ``python -c code`` process."""
    ps = ProcessSpec(
        name=name,
        component=name,
        command=(PY, "-c", code),
        ready=str(spec.pop("ready", "started")),
        **spec,
    )  # type: ignore[arg-type]
    return ResolvedProcess(spec=ps, argv=(PY, "-c", code), env={})


SLEEPER = "import time\nwhile True: time.sleep(0.1)"

IGNORE_TERM = (
    "import signal, time\n"
    "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
    "print('ignoring-%d' % 1, flush=True)\n"
    "while True: time.sleep(0.1)"
)


def with_grandchild(pidfile: Path) -> str:
    """Code of a child that starts a sleeping grandchild and writes the grandchild's pid."""
    return (
        "import subprocess, sys, time\n"
        f"g = subprocess.Popen([sys.executable, '-c', 'import time\\ntime.sleep(600)'])\n"
        f"open({str(pidfile)!r}, 'w').write(str(g.pid))\n"
        "while True: time.sleep(0.1)"
    )
