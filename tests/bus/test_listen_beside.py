"""A peer given only --connect also listens on the interface that reaches its endpoint."""

from __future__ import annotations

import json

from components import bus, zenoh_transport


def _listen(**options) -> list[str]:
    return json.loads(
        zenoh_transport.zenoh_config(bus.BusOptions(**options)).get_json("listen/endpoints")
    )


def test_a_peer_that_only_connects_also_listens_beside_its_endpoint():
    assert _listen(connect=("tcp/127.0.0.1:7447",)) == ["tcp/127.0.0.1:0"]
    assert _listen(connect=("tcp/localhost:7447",)) == ["tcp/127.0.0.1:0"]


def test_explicit_listen_clients_and_unroutable_endpoints_are_left_alone():
    assert _listen(connect=("tcp/127.0.0.1:7447",), listen=("tcp/127.0.0.1:9",)) == [
        "tcp/127.0.0.1:9"
    ]
    assert _listen(connect=("tcp/127.0.0.1:7447",), mode="client") == []
    assert _listen() == []  # nowhere by default
    assert zenoh_transport.listen_beside(["udp/127.0.0.1:7447"]) is None
    assert zenoh_transport.listen_beside(["tcp/no-such-host.invalid:7447"]) is None
