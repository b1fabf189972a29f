"""The bridge's ROS 2 side: one zenoh client session to the ROS graph's router, as one node.

This is the one module besides :mod:`components.bus` that imports zenoh: the ROS graph is
another zenoh network (rmw_zenoh's key expressions and tokens, :mod:`components.ros2.rmw`),
reached through its router (``rmw_zenohd``, ``tcp/127.0.0.1:7447`` by default). A plain peer
sees nothing of a ROS graph behind ``rmw_zenohd`` (rmw_zenoh issues #625 and #929); a client
session does.

Publishers put CDR with the 33-byte attachment (one GID and one gap-free sequence each);
transient-local ones are zenoh advanced publishers with a cache of ``depth`` samples and
publisher detection, as rmw_zenoh declares them, so a late subscriber gets the last sample.
Subscriptions hand every sample to ``on_sample(attachment, hash, payload)`` (any type hash:
the bridge rejects and counts a wrong one).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from typing import Any

import zenoh
import zenoh.ext

from components.ros2 import rmw
from components.ros2.messages import RosType

log = logging.getLogger("ddr.ros2")


class GraphError(OSError):
    """The ROS side's session cannot be opened."""


def client_config(endpoint: str) -> zenoh.Config:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("client"))
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    # zenoh's advanced publisher (transient local) needs timestamps
    cfg.insert_json5("timestamping/enabled", "true")
    # a router that cannot be reached is an error at start, not a session retrying forever
    cfg.insert_json5("connect/timeout_ms", "5000")
    cfg.insert_json5("connect/exit_on_failure", "true")
    return cfg


class RosPublisher:
    """One ROS publisher: its data key, token, GID and sequence."""

    def __init__(self, put: Callable[..., None], key: str, seq: rmw.Sequencer) -> None:
        self._put = put
        self.key = key
        self.sequencer = seq

    def put(self, payload: bytes, t_ns: int) -> None:
        self._put(payload, attachment=self.sequencer.next(t_ns))


class RosGraph:
    """A node ``<namespace>/<name>`` on the ROS graph behind ``endpoint``."""

    def __init__(
        self, endpoint: str, namespace: str, name: str, distro: str, domain: int = 0
    ) -> None:
        self.namespace = namespace
        self.name = name
        self.distro = distro
        self.domain = domain
        try:
            self.session = zenoh.open(client_config(endpoint))
        except zenoh.ZError as exc:
            log.debug("ros2: zenoh.open: %s", exc)
            raise GraphError(
                f"cannot reach the ROS router at {endpoint} within 5 s: is rmw_zenohd running?"
            ) from None
        self.zid = str(self.session.info.zid())
        self._next_id = 0
        self.nid = self._id()
        self._entities: list[Any] = []
        self.node_token = rmw.node_token(domain, self.zid, self.nid, namespace, name)
        self._tokens = [self.session.liveliness().declare_token(self.node_token)]

    def _id(self) -> int:
        n = self._next_id
        self._next_id += 1
        return n

    def _endpoint(self, kind: rmw.EntityKind, topic: str, rtype: RosType, qos: rmw.QoS) -> str:
        fqn = rmw.qualified(self.namespace, topic)
        return rmw.endpoint_token(
            self.domain,
            self.zid,
            self.nid,
            self._id(),
            kind,
            self.namespace,
            self.name,
            fqn,
            rtype.name,
            rtype.wire_hash(self.distro),
            qos,
        )

    def key(self, topic: str, rtype: RosType) -> str:
        fqn = rmw.qualified(self.namespace, topic)
        return rmw.data_key(self.domain, fqn, rtype.name, rtype.wire_hash(self.distro))

    def publisher(self, topic: str, rtype: RosType, qos: rmw.QoS) -> RosPublisher:
        token = self._endpoint("MP", topic, rtype, qos)
        key = self.key(topic, rtype)
        reliability = (
            zenoh.Reliability.RELIABLE
            if qos.reliability == rmw.RELIABLE
            else zenoh.Reliability.BEST_EFFORT
        )
        if qos.durability == rmw.TRANSIENT_LOCAL:
            pub = zenoh.ext.declare_advanced_publisher(
                self.session,
                key,
                cache=zenoh.ext.CacheConfig(max_samples=max(qos.depth, 1)),
                publisher_detection=True,
                reliability=reliability,
            )
        else:
            pub = self.session.declare_publisher(key, reliability=reliability)
        self._entities.append(pub)
        self._tokens.append(self.session.liveliness().declare_token(token))
        return RosPublisher(pub.put, key, rmw.Sequencer(token))

    def subscribe(
        self,
        topic: str,
        rtype: RosType,
        qos: rmw.QoS,
        on_sample: Callable[[bytes | None, str, bytes], None],
    ) -> str:
        """Subscribe to ``topic`` of any type hash; returns the token."""
        token = self._endpoint("MS", topic, rtype, qos)
        fqn = rmw.qualified(self.namespace, topic)
        wildcard = f"{self.domain}/{fqn.strip('/')}/{rmw.dds_type(rtype.name)}/*"

        def on_zenoh(sample: zenoh.Sample) -> None:
            hash_ = str(sample.key_expr).rsplit("/", 1)[-1]
            att = sample.attachment
            on_sample(None if att is None else att.to_bytes(), hash_, sample.payload.to_bytes())

        self._entities.append(self.session.declare_subscriber(wildcard, on_zenoh))
        self._tokens.append(self.session.liveliness().declare_token(token))
        return token

    def close(self) -> None:
        for ent in self._entities:
            ent.undeclare()
        for tok in self._tokens:
            tok.undeclare()
        self._entities.clear()
        self._tokens.clear()
        self.session.close()
