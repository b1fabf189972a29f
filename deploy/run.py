"""Run one console-script entry point: ``python -m deploy.run module:function [args...]``.

The launcher starts ``entry`` processes this way, with its own interpreter, so a profile does
not depend on where the console scripts were installed; ``ps`` still shows which entry runs.
The function is called as ``function(argv)`` and its return value is the exit status.
"""

from __future__ import annotations

import importlib
import sys


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args or ":" not in args[0]:
        print("usage: python -m deploy.run module:function [args...]", file=sys.stderr)
        return 2
    module_name, func_name = args[0].split(":", 1)
    func = getattr(importlib.import_module(module_name), func_name)
    sys.argv = [f"{module_name}:{func_name}", *args[1:]]
    rc = func(args[1:])
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
