"""A recorded bag read by a second, independent MCAP reader (``mcap`` + ``mcap-ros2-support``).

rosbags wrote the bag; the ``mcap`` reader and the ``mcap_ros2`` decoder share no code with
it, so their agreement on the per-topic counts and on one decoded message of each type is
what another rosbag2/MCAP tool sees. The metadata must carry the publishers' offered QoS
profiles and the run's ``custom_data``.
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from ipc_bringup.graph import TOPICS, GraphOptions, run_graph

pytestmark = pytest.mark.graph
REPO = Path(__file__).resolve().parents[2]
# the QoS the nodes offer on the lockstep topics (RELIABLE, volatile: their STATE_QOS/QOS)
STATE_TOPICS = ("/joint_states", "/clock", "/hand_sim/contacts", "/surface_normals",
                "/effort_controller/commands")


def _same(a: Any, b: Any, path: str) -> None:
    """Assert a rosbags message (dataclass) equals an mcap_ros2 one (attributes), deeply."""
    if dataclasses.is_dataclass(a):
        # the message fields (ROS field names are lower case, constants upper case;
        # __msgtype__ is rosbags' own)
        for f in dataclasses.fields(a):
            if f.name.startswith("__") or f.name.isupper():
                continue
            _same(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, np.ndarray) or isinstance(b, (bytes, bytearray)):
        got = np.frombuffer(bytes(b), dtype=a.dtype) if isinstance(b, (bytes, bytearray)) \
            else np.asarray(b, dtype=a.dtype)
        assert np.array_equal(a, got), path
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{path}[{i}]")
    elif isinstance(a, float):
        assert a == b or (np.isnan(a) and np.isnan(b)), (path, a, b)
    else:
        assert a == b, (path, a, b)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """A bag of a short rotz run with every topic (markers and diagnostics included)."""
    import os

    from ipc_bringup.graph import graph_env
    from tests.graph.conftest import unique_domain

    env = graph_env({**os.environ, "ROS_DOMAIN_ID": unique_domain(),
                     "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    bag = tmp_path_factory.mktemp("mcap") / "bag"
    # markers every 10 ticks: a MarkerArray in the bag without its CPU on every tick
    opts = GraphOptions(scenario="rotz", mode="ipc_if", duration=0.5, record=str(bag),
                        markers_every=10, quiet=True, timeout=150.0)
    res = run_graph(opts, env)
    assert res["status"] == "done", res
    return bag, res


def _meta(bag: Path) -> dict[str, Any]:
    return yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def test_second_reader_counts_and_decodes_every_type(recorded: tuple[Path, Any]) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    bag, res = recorded
    meta = _meta(bag)
    (rel,) = meta["relative_file_paths"]
    meta_counts = {t["topic_metadata"]["name"]: t["message_count"]
                   for t in meta["topics_with_message_count"]}
    assert set(meta_counts) == set(TOPICS)

    ts = get_typestore(Stores.ROS2_JAZZY)
    first_rosbags: dict[str, tuple[str, bytes]] = {}  # type -> (topic, raw) of its first message
    rosbags_counts = dict.fromkeys(meta_counts, 0)
    with Reader(bag) as reader:
        for conn, _t, raw in reader.messages():
            rosbags_counts[conn.topic] += 1
            first_rosbags.setdefault(conn.msgtype, (conn.topic, bytes(raw)))

    mcap_counts: dict[str, int] = {}
    decoded: dict[str, tuple[str, Any, bytes]] = {}  # type -> (topic, decoded, raw)
    with open(bag / rel, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topic_of = {cid: ch.topic for cid, ch in summary.channels.items()}
        for schema, channel, message, msg in reader.iter_decoded_messages():
            mcap_counts[channel.topic] = mcap_counts.get(channel.topic, 0) + 1
            decoded.setdefault(schema.name,
                               (channel.topic, msg, bytes(message.data)))
        stats = {topic_of[cid]: n for cid, n in summary.statistics.channel_message_counts.items()}
        schemas = {s.name for s in summary.schemas.values()}

    print("per-topic counts (metadata):", meta_counts)
    for topic, n in meta_counts.items():
        assert mcap_counts.get(topic, 0) == n, f"{topic}: mcap read {mcap_counts.get(topic)}, " \
                                               f"metadata {n}"
        assert stats.get(topic, 0) == n, topic
        assert rosbags_counts[topic] == n, topic
    assert {t: n for t, n in meta_counts.items() if n} == \
        {t: n for t, n in res["recorded"].items() if n}
    # every type of the interface table, each decoded by mcap_ros2 from the schema the bag
    # carries, equals rosbags' decoding of the same message
    types = set(TOPICS.values())
    assert types <= schemas
    # the only topic without a publisher in a launcher run is the user's desired pose (the
    # disturbance's single zero wrench waits until its writer has matched the recorder)
    empty = {t for t, n in meta_counts.items() if n == 0}
    assert empty == {"/ipc_controller/desired_pose"}
    assert set(decoded) == types
    for msgtype, (topic, msg, raw) in decoded.items():
        assert first_rosbags[msgtype] == (topic, raw), msgtype
        _same(ts.deserialize_cdr(raw, msgtype), msg, f"{topic}")
    js = decoded["sensor_msgs/msg/JointState"][1]
    assert len(js.name) == 16 and len(js.position) == 16


def test_metadata_has_offered_qos_and_custom_data(recorded: tuple[Path, Any]) -> None:
    from mcap.reader import make_reader

    bag, _res = recorded
    meta = _meta(bag)
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
           for t in meta["topics_with_message_count"]}
    # one profile per publisher; the desired pose has none in a launcher run
    assert qos["/ipc_controller/desired_pose"] == []
    for topic, profiles in qos.items():
        if topic != "/ipc_controller/desired_pose":
            assert profiles, f"{topic}: no offered QoS profile"
    for topic in STATE_TOPICS:
        (prof,) = qos[topic]
        assert prof["reliability"] == "reliable", (topic, prof)
        assert prof["durability"] == "volatile", (topic, prof)
        assert {"history", "depth", "deadline", "lifespan", "liveliness",
                "liveliness_lease_duration", "avoid_ros_namespace_conventions"} <= set(prof)
    # four nodes publish diagnostics
    assert len(qos["/diagnostics"]) == 4
    # an MCAP-only tool finds the same profiles in the channel metadata
    (rel,) = meta["relative_file_paths"]
    with open(bag / rel, "rb") as fh:
        channels = make_reader(fh).get_summary().channels.values()
        in_mcap = {ch.topic: yaml.safe_load(ch.metadata["offered_qos_profiles"]) or []
                   for ch in channels}
    assert in_mcap == qos

    custom = meta["custom_data"]
    assert custom["scenario"] == "rotz"
    assert custom["mode"] == "ipc_if"
    assert custom["hand"] == "thesis"
    # hand_sim's object: no object parameter given, the thesis hand's default object
    from ipc_core.model.hand_description import hand_by_name
    from ipc_core.model.scales import default_object

    obj = default_object(hand_by_name("thesis"))
    assert (custom["object"], custom["object_size"], custom["object_mass"]) == \
        (obj.shape, str(list(obj.size)), str(obj.mass))
    rev = custom["revision"]
    assert rev
    if shutil.which("git") and (REPO / ".git").exists():
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True,
                              text=True, check=True, timeout=10).stdout.strip()
        short = rev.removesuffix("-dirty").rsplit("-g", 1)[-1]
        assert head.startswith(short), (rev, head)
