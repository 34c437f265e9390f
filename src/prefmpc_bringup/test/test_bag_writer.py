"""BagWriter: bags read back by third-party readers only, and a killed writer's file stays readable.

Which reader handles a killed writer's `.mcap` (no summary, no footer, no metadata.yaml), as
measured here with mcap 1.6.0 and rosbags 0.11.9:
- `mcap.reader.NonSeekingReader` (or `make_reader` on a non-seekable stream) with
  `iter_messages(log_time_order=False)` / `iter_decoded_messages(log_time_order=False)` yields
  every message of every complete chunk in file order, then raises `mcap.exceptions.EndOfFile`.
  (With the default `log_time_order=True` it sorts first, so the EndOfFile comes before any
  message is yielded.)
- `make_reader` on a seekable file (`SeekingReader`) fails: it reads the footer from the end of
  the file, which is not there.
- rosbags' `AnyReader` fails on the bare `.mcap` ("File end magic is invalid") and on the folder
  (no metadata.yaml).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from prefmpc_bringup.bag_writer import BagWriter
from prefmpc_bringup.typestore import prefmpc_typestore, rosbags_type

STORE = prefmpc_typestore()
T = STORE.types


def stamp(sec: int) -> Any:
    return T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](sec, 7 * sec), "é-frame")


def trajectory(seed: int) -> Any:
    rng = np.random.default_rng(seed)
    return T["prefmpc_msgs/msg/Trajectory"](
        6, 2, 3, rng.normal(size=24), rng.normal(size=6), rng.normal(size=6), f"c0_{seed}", 4, 9
    )


def sample_messages() -> list[tuple[str, str, Any]]:
    """(topic, ROS type, rosbags message) with distinct non-default values, in write order."""
    compare = "prefmpc_msgs/srv/Compare"
    event = T[rosbags_type(f"{compare}_Event")](
        T["service_msgs/msg/ServiceEventInfo"](
            2, T["builtin_interfaces/msg/Time"](5, 6), np.arange(16, dtype=np.uint8), 3
        ),
        [T[rosbags_type(f"{compare}_Request")]("q-1", trajectory(1), trajectory(2))],
        [
            T[rosbags_type(f"{compare}_Response")](
                1, "oracle", "ok ü", T["builtin_interfaces/msg/Duration"](0, 1234)
            )
        ],
    )
    return [
        (
            "/plant/state",
            "prefmpc_msgs/msg/PlantState",
            T["prefmpc_msgs/msg/PlantState"](
                stamp(1), 3, 4, 50, np.array([0.1, -0.2, 0.3]), np.array([0.1])
            ),
        ),
        (
            "/mpc/control",
            "prefmpc_msgs/msg/Control",
            T["prefmpc_msgs/msg/Control"](
                stamp(2), 3, 4, np.array([1.5, -2.5]), 7, 1, "solved inaccurate", 25, 1e-3
            ),
        ),
        (
            "/mpc/theta",
            "prefmpc_msgs/msg/ObjectiveParams",
            T["prefmpc_msgs/msg/ObjectiveParams"](
                header=stamp(3),
                version=7,
                nx=2,
                nu=1,
                q=np.eye(2).ravel(),
                r=np.array([0.5]),
                p=2 * np.eye(2).ravel(),
                strategy="pool",
                iteration=5,
                controller="learned_k5",
            ),
        ),
        (
            "/prefmpc/pending",
            "prefmpc_msgs/msg/PendingQuery",
            T["prefmpc_msgs/msg/PendingQuery"](
                stamp(4), "q-1", trajectory(3), trajectory(4), 2, 8, True
            ),
        ),
        ("/clock", "rosgraph_msgs/msg/Clock", T["rosgraph_msgs/msg/Clock"](stamp(5).stamp)),
        ("/prefmpc/compare/_service_event", f"{compare}_Event", event),
        (
            "/plant/state",
            "prefmpc_msgs/msg/PlantState",
            T["prefmpc_msgs/msg/PlantState"](stamp(6), 3, 5, 50, np.array([0.2]), np.array([])),
        ),
    ]


def plain(msg: Any, typename: str, store: Any) -> Any:
    """A message's values as plain Python, read by field name: works for any reader's objects."""
    values = {}
    for name, (node, detail) in store.fielddefs[typename][1]:
        value = getattr(msg, name)
        if node.name == "NAME":
            values[name] = plain(value, detail, store)
        elif node.name in ("SEQUENCE", "ARRAY"):
            (inner_node, inner), _ = detail
            if inner_node.name == "NAME":
                values[name] = [plain(v, inner, store) for v in value]
            else:
                values[name] = [v.item() if hasattr(v, "item") else v for v in value]
        else:
            values[name] = value.item() if hasattr(value, "item") else value
    return values


def write_bag(folder: Path) -> list[tuple[str, str, Any, bytes]]:
    written = []
    with BagWriter(folder, typestore=STORE) as bag:
        channels: dict[str, int] = {}
        for index, (topic, ros_type, msg) in enumerate(sample_messages()):
            if topic not in channels:
                channels[topic] = bag.add_topic(topic, ros_type)
            data = STORE.serialize_cdr(msg, rosbags_type(ros_type))
            bag.write(channels[topic], data, 1_000_000_000 + index, 999_000_000 + index)
            written.append((topic, ros_type, msg, data))
    return written


def test_bag_reads_back_with_rosbags_anyreader(tmp_path):
    written = write_bag(tmp_path / "bag")

    with AnyReader([tmp_path / "bag"]) as reader:
        read = [(c.topic, c.msgtype, t, data) for c, t, data in reader.messages()]
        decoded = [reader.deserialize(data, rosbags_type(msgtype)) for _, msgtype, _, data in read]
        learned = reader.typestore  # the types learned from the definitions in the file
    assert [(topic, ros_type, data) for topic, ros_type, _, data in written] == [
        (topic, msgtype, data) for topic, msgtype, _, data in read
    ]
    assert [t for _, _, t, _ in read] == [1_000_000_000 + i for i in range(len(written))]
    for (_, ros_type, msg, _), got in zip(written, decoded, strict=True):
        name = rosbags_type(ros_type)
        assert plain(got, name, learned) == plain(msg, name, STORE)


def test_bag_reads_back_with_mcap_ros2(tmp_path):
    """mcap_ros2 decodes every message type; it cannot decode service events at all.

    Its vendored rosidl parser only accepts message names matching `^[A-Z][A-Za-z0-9]*$`, which
    rejects `Compare_Event` itself (and rosbags' `pkg/srv/X_Request` field types), so those
    channels are read as bytes here.
    """
    written = write_bag(tmp_path / "bag")
    messages = [w for w in written if "/srv/" not in w[1]]

    with (tmp_path / "bag" / "bag_0.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        decoded = [
            (channel.topic, schema.name, msg.log_time, msg.publish_time, value)
            for schema, channel, msg, value in reader.iter_decoded_messages(
                topics=sorted({topic for topic, *_ in messages})
            )
        ]
    assert header.profile == "ros2"
    assert [(topic, schema) for topic, schema, *_ in decoded] == [(t, r) for t, r, *_ in messages]
    for (_, ros_type, msg, _), (*_, log_time, publish_time, value) in zip(
        messages, decoded, strict=True
    ):
        assert plain(value, ros_type, STORE) == plain(msg, ros_type, STORE)
        assert publish_time == log_time - 1_000_000
    schemas = {schema.name: schema for schema in summary.schemas.values()}
    assert {schema.encoding for schema in schemas.values()} == {"ros2msg"}
    assert (
        "\nMSG: prefmpc_msgs/Trajectory\n" in schemas["prefmpc_msgs/msg/PendingQuery"].data.decode()
    )
    for channel in summary.channels.values():
        assert channel.message_encoding == "cdr"
        assert yaml.safe_load(channel.metadata["offered_qos_profiles"]) == []
        assert channel.metadata["topic_type_hash"].startswith("RIHS01_") or (
            channel.topic.endswith("/_service_event") and channel.metadata["topic_type_hash"] == ""
        )


def test_metadata_yaml_counts_and_times(tmp_path):
    written = write_bag(tmp_path / "bag")
    info = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"
    ]

    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["bag_0.mcap"]
    assert info["message_count"] == len(written)
    assert info["starting_time"] == {"nanoseconds_since_epoch": 1_000_000_000}
    assert info["duration"] == {"nanoseconds": len(written) - 1}
    counts = {
        t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"])
        for t in info["topics_with_message_count"]
    }
    assert counts["/plant/state"] == ("prefmpc_msgs/msg/PlantState", 2)
    assert counts["/prefmpc/compare/_service_event"] == ("prefmpc_msgs/srv/Compare_Event", 1)
    assert sum(count for _, count in counts.values()) == len(written)


def test_offered_qos_profiles_as_rosbags_writes_them(tmp_path):
    infinite = QosTime(9223372036, 854775807)
    qos = Qos(
        QosHistory.KEEP_LAST,
        1,
        QosReliability.RELIABLE,
        QosDurability.TRANSIENT_LOCAL,
        infinite,
        infinite,
        QosLiveliness.AUTOMATIC,
        infinite,
        False,
    )
    with BagWriter(tmp_path / "bag", typestore=STORE) as bag:
        bag.add_topic("/mpc/theta", "prefmpc_msgs/msg/ObjectiveParams", [qos])

    with AnyReader([tmp_path / "bag" / "bag_0.mcap"]) as reader:  # the channel metadata only
        (connection,) = reader.connections
        assert connection.ext.offered_qos_profiles == [qos]
    with AnyReader([tmp_path / "bag"]) as reader:  # metadata.yaml
        (connection,) = reader.connections
        assert connection.ext.offered_qos_profiles == [qos]


def test_refuses_to_overwrite_a_non_empty_folder(tmp_path):
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "old.mcap").write_bytes(b"x")
    with pytest.raises(FileExistsError, match="not overwriting"):
        BagWriter(tmp_path / "bag")
    BagWriter(tmp_path / "empty").close()  # an empty or missing folder is fine


# Writes std_msgs/UInt32 counting up at about 200 Hz until killed; prints after each write
# "index monotonic_before_write monotonic_after_write".
_KILLED_WRITER = textwrap.dedent(
    """
    import sys, time
    from prefmpc_bringup.bag_writer import BagWriter
    from prefmpc_bringup.typestore import prefmpc_typestore
    store = prefmpc_typestore()
    bag = BagWriter(sys.argv[1], flush_period=0.5, typestore=store)
    channel = bag.add_topic("/count", "std_msgs/msg/UInt32")
    UInt32 = store.types["std_msgs/msg/UInt32"]
    deadline = time.monotonic() + 120
    index = 0
    while time.monotonic() < deadline:
        before = time.monotonic()
        data = store.serialize_cdr(UInt32(index), "std_msgs/msg/UInt32")
        bag.write(channel, data, time.time_ns())
        print(index, before, time.monotonic(), flush=True)
        index += 1
        time.sleep(0.005)
    """
)


def read_until_end_of_file(path: Path) -> list[int]:
    """The counts in a footerless file, read linearly in file order as far as it goes."""
    counts = []
    with path.open("rb") as f:
        reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        try:
            for _, channel, _, value in reader.iter_decoded_messages(log_time_order=False):
                assert channel.topic == "/count"
                counts.append(value.data)
        except EndOfFile:
            return counts
    raise AssertionError(f"{path} has a footer: the writer was not killed")


def test_killed_writer_leaves_a_readable_file(tmp_path):
    """SIGKILL after about 2.5 s: every message older than one flush period is on disk.

    Message i is certainly flushed once a later write began at least `flush_period` after
    write i returned (that write's flush check sees the period elapsed); the test counts those
    from the writer's own report, so it makes no assumption about the machine's speed.
    """
    folder = tmp_path / "bag"
    process = subprocess.Popen(
        [sys.executable, "-c", _KILLED_WRITER, str(folder)], stdout=subprocess.PIPE, text=True
    )
    reports: list[tuple[int, float, float]] = []
    try:
        for line in process.stdout:
            index, before, after = line.split()
            reports.append((int(index), float(before), float(after)))
            if reports[-1][2] - reports[0][1] > 2.5:
                break
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    last_start = reports[-1][1]
    flushed = sum(1 for _, _, after in reports if after + 0.5 <= last_start)
    assert flushed > 0

    assert not (folder / "metadata.yaml").exists()
    read = read_until_end_of_file(folder / "bag_0.mcap")
    assert read == list(range(len(read)))
    assert flushed <= len(read) <= len(reports)

    with (folder / "bag_0.mcap").open("rb") as f, pytest.raises(McapError):
        list(make_reader(f).iter_messages())  # a SeekingReader: looks for the footer first
    with pytest.raises(AnyReaderError, match="magic"), AnyReader([folder / "bag_0.mcap"]):
        pass
