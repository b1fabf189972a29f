"""rmw_zenoh's wire format, pure: key expressions, liveliness tokens, QoS strings, attachments.

Everything here follows ``docs/design.md`` of ros2/rmw_zenoh (sections "Topic and Service name
mapping to Zenoh key expressions", "Graph Cache", "Publishers", "Quality of Service") and its
sources ``liveliness_utils.cpp`` (``qos_to_keyexpr``, the GID), ``qos.cpp`` (the default
profile) and ``attachment_helpers.cpp``. No I/O and no zenoh: strings and bytes only.

* Data key: ``<domain>/<fully qualified name without its leading slash>/<dds type>/<hash>``
  (:func:`data_key`); the DDS type of ``nav_msgs/msg/Odometry`` is
  ``nav_msgs::msg::dds_::Odometry_`` (:func:`dds_type`).
* Tokens: ``@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<node>`` for a node,
  ``.../<nid>/<eid>/<MP|MS|SS|SC>/<enclave>/<namespace>/<node>/<topic>/<type>/<hash>/<qos>``
  for an endpoint, every name mangled (``/`` -> ``%``, an empty name ``%``).
* QoS: ``rel:dur:hist,depth:dl_s,dl_ns:ls_s,ls_ns:liv,lease_s,lease_ns``, each field empty
  when it equals the default profile (RELIABLE, VOLATILE, KEEP_LAST 42).
* Attachment of every sample: int64 LE sequence (from 1, +1 per sample of one publisher),
  int64 LE source time [ns], the GID length (16), the 16-byte GID = XXH3-128 of the
  publisher's token (low 64 bits then high 64 bits, little-endian).
* Humble's rmw_zenoh (0.1.x) has no type hashes: it writes ``TypeHashNotSupported``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Literal

import xxhash

DISTROS = ("humble", "jazzy", "kilted", "rolling")
DEFAULT_DISTRO = "jazzy"
#: What Humble's rmw_zenoh writes in place of a type hash.
TYPE_HASH_NOT_SUPPORTED = "TypeHashNotSupported"

ADMIN_SPACE = "@ros2_lv"
EntityKind = Literal["NN", "MP", "MS", "SS", "SC"]

# rmw's enumerations (rmw/types.h)
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2
AUTOMATIC = 1

ATTACHMENT_SIZE = 33
GID_SIZE = 16
_ATTACHMENT = struct.Struct("<qqB16s")


class RmwError(ValueError):
    """A token, QoS string or attachment that does not follow rmw_zenoh's format."""


# ------------------------------------------------------------------------------ names
def mangle(name: str) -> str:
    """``/`` -> ``%``; an empty name is ``%`` (design.md, "Graph Cache")."""
    return name.replace("/", "%") if name else "%"


def qualified(namespace: str, name: str) -> str:
    """The fully qualified name of ``name`` in ``namespace``: an absolute name stays as it is
    (``/tf``), a relative one goes under the namespace (``odom`` in ``/ddr1`` -> ``/ddr1/odom``)."""
    if name.startswith("/"):
        return name
    ns = namespace.rstrip("/")
    return f"{ns}/{name}"


def dds_type(ros_type: str) -> str:
    """``pkg/msg/Type`` -> ``pkg::msg::dds_::Type_`` (the CDR type name)."""
    try:
        pkg, kind, name = ros_type.split("/")
    except ValueError:
        raise RmwError(f"type must be pkg/msg/Name, got {ros_type!r}") from None
    return f"{pkg}::{kind}::dds_::{name}_"


def ros_type(dds: str) -> str:
    """Inverse of :func:`dds_type`."""
    parts = dds.split("::")
    if len(parts) != 4 or parts[2] != "dds_" or not parts[3].endswith("_"):
        raise RmwError(f"not a DDS type name: {dds!r}")
    return f"{parts[0]}/{parts[1]}/{parts[3][:-1]}"


def type_hash(distro: str, rihs01: str) -> str:
    """The hash written in keys and tokens: the RIHS01 hash, or Humble's literal."""
    if distro not in DISTROS:
        raise RmwError(f"unknown distro {distro!r}; expected one of {', '.join(DISTROS)}")
    return TYPE_HASH_NOT_SUPPORTED if distro == "humble" else rihs01


def data_key(domain: int, fqn: str, ros_type_name: str, hash_: str) -> str:
    """``<domain>/<fqn without its slashes at the ends>/<dds type>/<hash>``."""
    return f"{domain}/{fqn.strip('/')}/{dds_type(ros_type_name)}/{hash_}"


# ------------------------------------------------------------------------------ QoS
@dataclass(frozen=True)
class QoS:
    """A ROS 2 QoS profile as rmw_zenoh encodes it; the defaults are its default profile."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 42
    deadline: tuple[int, int] = (0, 0)
    lifespan: tuple[int, int] = (0, 0)
    liveliness: int = AUTOMATIC
    lease: tuple[int, int] = (0, 0)

    def key(self) -> str:
        """The compact string of ``qos_to_keyexpr``: a default field is left empty."""
        d = QoS()

        def f(value: object, default: object) -> str:
            return "" if value == default else str(value)

        return (
            f"{f(self.reliability, d.reliability)}:{f(self.durability, d.durability)}:"
            f"{f(self.history, d.history)},{f(self.depth, d.depth)}:"
            f"{f(self.deadline[0], 0)},{f(self.deadline[1], 0)}:"
            f"{f(self.lifespan[0], 0)},{f(self.lifespan[1], 0)}:"
            f"{f(self.liveliness, d.liveliness)},{f(self.lease[0], 0)},{f(self.lease[1], 0)}"
        )

    @classmethod
    def parse(cls, text: str) -> QoS:
        """Inverse of :meth:`key` (``keyexpr_to_qos``)."""
        parts = text.split(":")
        if len(parts) != 6:
            raise RmwError(f"QoS string needs 6 ':'-separated fields, got {text!r}")
        groups = [p.split(",") for p in parts]
        if [len(g) for g in groups] != [1, 1, 2, 2, 2, 3]:
            raise RmwError(f"bad QoS string {text!r}")
        d = cls()

        def n(s: str, default: int) -> int:
            try:
                return int(s) if s else default
            except ValueError:
                raise RmwError(f"bad number {s!r} in QoS string {text!r}") from None

        return cls(
            reliability=n(groups[0][0], d.reliability),
            durability=n(groups[1][0], d.durability),
            history=n(groups[2][0], d.history),
            depth=n(groups[2][1], d.depth),
            deadline=(n(groups[3][0], 0), n(groups[3][1], 0)),
            lifespan=(n(groups[4][0], 0), n(groups[4][1], 0)),
            liveliness=n(groups[5][0], d.liveliness),
            lease=(n(groups[5][1], 0), n(groups[5][2], 0)),
        )


#: ``/tf``'s profile (tf2_ros's TransformBroadcaster: depth 100).
QOS_TF = QoS(depth=100)
#: ``/tf_static``'s (tf2_ros's StaticTransformBroadcaster: transient local, depth 1).
QOS_LATCHED = QoS(durability=TRANSIENT_LOCAL, depth=1)
#: A plain topic (rclcpp's default depth 10).
QOS_DEFAULT = QoS(depth=10)


# ------------------------------------------------------------------------------ tokens
def node_token(
    domain: int, zid: str, nid: int, namespace: str, node: str, enclave: str = ""
) -> str:
    """A node's liveliness token (entity kind ``NN``: its id twice)."""
    return (
        f"{ADMIN_SPACE}/{domain}/{zid}/{nid}/{nid}/NN/{mangle(enclave)}/{mangle(namespace)}/{node}"
    )


def endpoint_token(
    domain: int,
    zid: str,
    nid: int,
    eid: int,
    kind: EntityKind,
    namespace: str,
    node: str,
    fqn: str,
    ros_type_name: str,
    hash_: str,
    qos: QoS,
    enclave: str = "",
) -> str:
    """A publisher's (``MP``), subscription's (``MS``), service's or client's token."""
    return (
        f"{ADMIN_SPACE}/{domain}/{zid}/{nid}/{eid}/{kind}/{mangle(enclave)}/{mangle(namespace)}/"
        f"{node}/{mangle(fqn)}/{dds_type(ros_type_name)}/{hash_}/{qos.key()}"
    )


@dataclass(frozen=True)
class Endpoint:
    """An endpoint token read back: what ``ros2 topic info -v`` shows of it."""

    domain: int
    zid: str
    nid: int
    eid: int
    kind: str
    namespace: str
    node: str
    topic: str
    ros_type: str
    hash: str
    qos: QoS


def parse_endpoint(token: str) -> Endpoint:
    """Read an endpoint token (the inverse of :func:`endpoint_token`)."""
    parts = token.split("/")
    if len(parts) != 13 or parts[0] != ADMIN_SPACE or parts[5] not in ("MP", "MS", "SS", "SC"):
        raise RmwError(f"not an rmw_zenoh endpoint token: {token!r}")

    def unmangle(s: str) -> str:
        return "" if s == "%" else s.replace("%", "/")

    try:
        domain, nid, eid = int(parts[1]), int(parts[3]), int(parts[4])
    except ValueError:
        raise RmwError(f"bad ids in token {token!r}") from None
    return Endpoint(
        domain,
        parts[2],
        nid,
        eid,
        parts[5],
        unmangle(parts[7]),
        parts[8],
        unmangle(parts[9]),
        ros_type(parts[10]),
        parts[11],
        QoS.parse(parts[12]),
    )


def gid(token: str) -> bytes:
    """An entity's 16-byte GID: XXH3-128 of its token, low 64 bits then high, little-endian."""
    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(16, "little")


# ------------------------------------------------------------------------------ attachment
@dataclass(frozen=True)
class Attachment:
    """The 33 bytes rmw_zenoh attaches to every sample."""

    seq: int
    t_ns: int
    gid: bytes

    def encode(self) -> bytes:
        return _ATTACHMENT.pack(self.seq, self.t_ns, GID_SIZE, self.gid)

    @classmethod
    def decode(cls, data: bytes | None) -> Attachment:
        if data is None:
            raise RmwError("no attachment")
        if len(data) != ATTACHMENT_SIZE:
            raise RmwError(f"attachment of {len(data)} bytes, expected {ATTACHMENT_SIZE}")
        seq, t_ns, n, g = _ATTACHMENT.unpack(data)
        if n != GID_SIZE:
            raise RmwError(f"attachment GID length {n}, expected {GID_SIZE}")
        return cls(seq, t_ns, g)


class Sequencer:
    """One publisher's GID and gap-free sequence: the attachment of each next sample."""

    def __init__(self, token: str) -> None:
        self.gid = gid(token)
        self.seq = 0

    def next(self, t_ns: int) -> bytes:
        self.seq += 1
        return Attachment(self.seq, t_ns, self.gid).encode()


class GapCounter:
    """What a subscription counts per publisher GID: samples, and samples lost in gaps."""

    def __init__(self) -> None:
        self._last: dict[bytes, int] = {}
        self.lost = 0

    def see(self, att: Attachment) -> int:
        """Record one sample; returns the number lost right before it (0 when in order)."""
        last = self._last.get(att.gid)
        self._last[att.gid] = att.seq
        if last is None or att.seq <= last + 1:
            return 0
        gap = att.seq - last - 1
        self.lost += gap
        return gap
