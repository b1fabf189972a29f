"""How a process joins the bus: the options and their shared command-line flags.

No zenoh here: the options are checked (exit 2) before any session opens, and a simulated run
builds its processes' options without importing zenoh.

The session-mode flag is ``--zenoh-mode`` (not zenoh's usual ``--mode``) because DESIGN.md gives
``--mode 0-3`` to the emulated firmware for the MD25's mode register.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import dataclass

from components.contract import DEFAULT_ROBOT

MODES = ("peer", "client", "router")


class BusError(RuntimeError):
    """The bus could not be configured or opened."""


#: Protocols whose locator is ``<host>:<port>`` (zenoh endpoint ``<proto>/<host>:<port>``).
_HOSTPORT_PROTOCOLS = ("tcp", "udp", "tls", "quic")


def _check_endpoint(ep: str) -> None:
    """``<proto>/<address>[?metadata][#config]``; for tcp/udp/tls/quic the address is
    ``<host>:<port>`` (IPv6 in brackets) with an integer port 0..65535."""
    bad = f"endpoint must look like tcp/127.0.0.1:7447, got {ep!r}"
    if not isinstance(ep, str):
        raise BusError(bad)
    proto, sep, address = ep.partition("/")
    address = address.partition("?")[0].partition("#")[0]
    if not sep or not proto or not address:
        raise BusError(bad)
    if proto not in _HOSTPORT_PROTOCOLS:
        return
    host, colon, port = address.rpartition(":")
    if not colon or not host or host in ("[", "[]") or any(c.isspace() for c in host):
        raise BusError(bad)
    if not (port.isascii() and port.isdigit() and int(port) <= 65535):
        raise BusError(f"endpoint {ep!r}: port must be an integer 0..65535, got {port!r}")


@dataclass(frozen=True)
class BusOptions:
    """How a process joins the bus.

    Parameters
    ----------
    robot : str
        Robot id, the second segment of every key.
    mode : str or None
        Zenoh session mode: ``peer``, ``client`` or ``router``; ``None`` keeps the mode of the
        config file, or ``peer`` without one.
    connect, listen : tuple of str
        Zenoh endpoints, e.g. ``tcp/127.0.0.1:7447``.
    zenoh_config : str or None
        Path of a zenoh JSON5 config file to start from.
    open_timeout_s : float or None
        A client session whose router cannot be reached keeps trying, saying so in the log
        every :data:`CLIENT_RETRY_S`; with this set it gives up after that many seconds
        (:class:`BusError`). None: it tries until the process is stopped.
    """

    robot: str = DEFAULT_ROBOT
    mode: str | None = None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    zenoh_config: str | None = None
    open_timeout_s: float | None = None

    def __post_init__(self) -> None:
        if self.mode is not None and self.mode not in MODES:
            raise BusError(f"mode must be one of {MODES}, got {self.mode!r}")
        if not self.robot or "/" in self.robot or any(c in self.robot for c in "*?$#"):
            raise BusError(f"robot id must be a plain key segment, got {self.robot!r}")
        for ep in self.connect + self.listen:
            _check_endpoint(ep)
        if self.zenoh_config is not None:
            # Found here (exit 2), not when the session opens (exit 1).
            if not os.path.isfile(self.zenoh_config):
                raise BusError(f"zenoh config {self.zenoh_config!r} is not a file")
            if not os.access(self.zenoh_config, os.R_OK):
                raise BusError(f"zenoh config {self.zenoh_config!r} is not readable")

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> BusOptions:
        """Build options from the flags added by :func:`add_bus_args`."""
        return cls(
            robot=args.robot,
            mode=args.zenoh_mode,
            connect=tuple(args.connect or ()),
            listen=tuple(args.listen or ()),
            zenoh_config=args.zenoh_config,
        )


def add_bus_args(parser: argparse.ArgumentParser) -> None:
    """Add the bus flags every process shares (like zenoh-python's examples)."""
    g = parser.add_argument_group("bus")
    g.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default %(default)s)")
    g.add_argument(
        "--zenoh-mode",
        choices=MODES,
        default=None,
        help="zenoh session mode (default: the config file's, else peer)",
    )
    g.add_argument(
        "--connect",
        "-e",
        action="append",
        metavar="ENDPOINT",
        help="zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable); a peer "
        "without --listen then also listens on a free port of the interface that reaches it",
    )
    g.add_argument(
        "--listen",
        "-l",
        action="append",
        metavar="ENDPOINT",
        help="zenoh endpoint to listen on (repeatable)",
    )
    g.add_argument(
        "--zenoh-config", metavar="FILE", help="zenoh JSON5 config file (TLS, access control, ...)"
    )
