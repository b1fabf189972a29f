"""rmw_zenoh's format reproduced: the examples of ros2/rmw_zenoh docs/design.md, exactly."""

import struct

import pytest
import xxhash

from components.ros2 import rmw
from components.ros2.messages import ros_type

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
ADD_TWO_INTS_HASH = "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"


def test_string_hash_from_rosbags_is_design_md_s():
    assert ros_type("jazzy", "std_msgs/msg/String").rihs01 == STRING_HASH


@pytest.mark.parametrize(
    ("domain", "fqn", "expected"),
    [
        (0, "/chatter", f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"),
        (0, "/robot1/chatter", f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"),
    ],
)
def test_data_keys_of_design_md(domain, fqn, expected):
    assert rmw.data_key(domain, fqn, "std_msgs/msg/String", STRING_HASH) == expected


def test_service_key_of_design_md():
    key = rmw.data_key(2, "/add_two_ints", "example_interfaces/srv/AddTwoInts", ADD_TWO_INTS_HASH)
    assert key == ("2/add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/" + ADD_TWO_INTS_HASH)


def test_node_token_of_design_md():
    zid = "aac3178e146ba6f1fc6e6a4085e77f21"
    assert rmw.node_token(2, zid, 0, "", "listener") == f"@ros2_lv/2/{zid}/0/0/NN/%/%/listener"


@pytest.mark.parametrize(
    ("zid", "kind", "node", "depth", "rtype", "topic", "hash_"),
    [
        ("aac3178e146ba6f1fc6e6a4085e77f21", "MS", "listener", 10, "std_msgs/msg/String",
         "/chatter", STRING_HASH),
        ("8b20917502ee955ac4476e0266340d5c", "MP", "talker", 7, "std_msgs/msg/String",
         "/chatter", STRING_HASH),
        ("f9980ee0495eaafb3e38f0d19e2eae12", "SS", "add_two_ints_server", 10,
         "example_interfaces/srv/AddTwoInts", "/add_two_ints", ADD_TWO_INTS_HASH),
        ("e1dc8d1b45ae8717fce78689cc655685", "SC", "add_two_ints_client", 10,
         "example_interfaces/srv/AddTwoInts", "/add_two_ints", ADD_TWO_INTS_HASH),
    ],
)  # fmt: skip
def test_endpoint_tokens_of_design_md(zid, kind, node, depth, rtype, topic, hash_):
    token = rmw.endpoint_token(
        2, zid, 0, 10, kind, "", node, topic, rtype, hash_, rmw.QoS(depth=depth)
    )
    dds = rmw.dds_type(rtype)
    name = topic.lstrip("/")
    assert token == (
        f"@ros2_lv/2/{zid}/0/10/{kind}/%/%/{node}/%{name}/{dds}/{hash_}/::,{depth}:,:,:,,"
    )
    back = rmw.parse_endpoint(token)
    assert (back.kind, back.node, back.topic, back.ros_type, back.hash, back.qos.depth) == (
        kind, node, topic, rtype, hash_, depth,
    )  # fmt: skip


def test_namespaced_endpoint_mangles_every_slash():
    token = rmw.endpoint_token(
        0, "ab", 0, 3, "MP", "/ddr1", "ddr_bridge", "/ddr1/smc/error",
        "geometry_msgs/msg/Vector3Stamped", "H", rmw.QoS(depth=10),
    )  # fmt: skip
    assert token == (
        "@ros2_lv/0/ab/0/3/MP/%/%ddr1/ddr_bridge/%ddr1%smc%error/"
        "geometry_msgs::msg::dds_::Vector3Stamped_/H/::,10:,:,:,,"
    )


def test_qos_strings_of_tf_and_tf_static():
    assert rmw.QOS_TF.key() == "::,100:,:,:,,"
    assert rmw.QOS_LATCHED.key() == ":1:,1:,:,:,,"
    assert rmw.QoS().key() == "::,:,:,:,,"  # the default profile: every field empty
    full = rmw.QoS(2, 1, 2, 5, (1, 2), (3, 4), 3, (5, 6))
    assert full.key() == "2:1:2,5:1,2:3,4:3,5,6"
    assert rmw.QoS.parse(full.key()) == full


@pytest.mark.parametrize("bad", ["", "::,10:,:,:", "x:::,:,:,,", "::,10:,:,:,:,,"])
def test_bad_qos_strings_are_refused(bad):
    with pytest.raises(rmw.RmwError):
        rmw.QoS.parse(bad)


def test_humble_writes_type_hash_not_supported():
    assert rmw.type_hash("humble", STRING_HASH) == "TypeHashNotSupported"
    assert rmw.type_hash("jazzy", STRING_HASH) == STRING_HASH
    with pytest.raises(rmw.RmwError):
        rmw.type_hash("iron", STRING_HASH)


def test_gid_is_xxh3_128_low_then_high_little_endian():
    token = (
        "@ros2_lv/0/ab/0/1/MP/%/%ddr1/ddr_bridge/%ddr1%odom/nav_msgs::msg::dds_::Odometry_/H/"
        "::,10:,:,:,,"
    )
    h = xxhash.xxh3_128(token.encode())
    low, high = h.intdigest() & (2**64 - 1), h.intdigest() >> 64
    assert rmw.gid(token) == struct.pack("<QQ", low, high)
    assert rmw.gid(token) == h.digest()[::-1]  # canonical form is big-endian


def test_attachment_bytes_and_gap_free_sequence():
    seq = rmw.Sequencer("@ros2_lv/0/ab/0/1/MP/%/%/n/%t/std_msgs::msg::dds_::String_/H/::,:,:,:,,")
    first, second = seq.next(1_700_000_000_123_456_789), seq.next(1_700_000_000_223_456_789)
    assert len(first) == 33
    assert first[:8] == (1).to_bytes(8, "little")
    assert first[8:16] == (1_700_000_000_123_456_789).to_bytes(8, "little")
    assert first[16] == 16 and first[17:] == seq.gid
    assert rmw.Attachment.decode(second).seq == 2


@pytest.mark.parametrize("bad", [None, b"", bytes(32), bytes(16) + b"\x08" + bytes(16)])
def test_bad_attachments_are_refused(bad):
    with pytest.raises(rmw.RmwError):
        rmw.Attachment.decode(bad)


def test_gap_counter_counts_lost_samples_per_publisher():
    g = rmw.GapCounter()
    a, b = b"a" * 16, b"b" * 16
    assert [g.see(rmw.Attachment(s, 0, a)) for s in (1, 2, 5)] == [0, 0, 2]
    assert g.see(rmw.Attachment(1, 0, b)) == 0
    assert g.lost == 2


# the types of the bridge: rosbags' RIHS01 hashes against an independent implementation
BRIDGE_TYPES = [
    "nav_msgs/msg/Odometry", "nav_msgs/msg/Path", "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/Vector3Stamped", "geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist",
    "sensor_msgs/msg/JointState", "diagnostic_msgs/msg/DiagnosticArray",
    "rosgraph_msgs/msg/Clock", "std_msgs/msg/String",
]  # fmt: skip


@pytest.mark.parametrize("name", BRIDGE_TYPES)
def test_rihs01_hashes_agree_with_ros2_pyterfaces(name):
    from ros2_pyterfaces import core
    from ros2_pyterfaces.core import all_msgs

    schema = getattr(all_msgs, name.rsplit("/", 1)[1])
    assert schema["__typename"] == name
    assert ros_type("jazzy", name).rihs01 == core.hash_rihs01(schema)
