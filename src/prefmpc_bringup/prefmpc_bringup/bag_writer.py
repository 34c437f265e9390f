"""A rosbag2 folder writer with MCAP storage in the ROS 2 profile, without ROS.

`ros2 bag record` is not available here (no rosbag2 wheels), so the recorder writes the same
layout itself: `<folder>/metadata.yaml` (rosbag2 metadata version 9) and `<folder>/<name>_0.mcap`
with zstd chunks, `ros2msg` schemas (the .msg text with its dependencies), `cdr` messages and
`offered_qos_profiles` / `topic_type_hash` channel metadata. Field for field this mirrors what
rosbags' own rosbag2 Writer (StoragePlugin.MCAP) writes, plus what rosbag2 adds (`topic_type_hash`
in the channel metadata, the `_0` file suffix, the `rosbag2` metadata record in the .mcap).

A killed process must leave a readable file: every `flush_period` seconds of wall time the
current chunk is closed and written to the OS, so at most the last period of messages is lost;
a background thread then fsyncs the file (a crash of the machine loses at most the chunks
written since its last fsync), so that the writer never waits for the disk (an fsync took up
to ~20 ms on the development VM, stalling the one-process graph by as much).
Such a file has no summary or footer and no metadata.yaml: mcap's `NonSeekingReader` reads it
linearly (`iter_messages(log_time_order=False)`, up to an `EndOfFile` at the cut), while
rosbags' AnyReader and mcap's seeking reader refuse it (see test_bag_writer.py).

A disk that fills up or turns read-only (an OSError in a write, a flush or the background
fsync) fails the writer for good: the error is kept, every later `write` or `flush` raises
`BagWriteError` (naming the file and the system's reason), and `close` only releases the file.
What was flushed before stays readable as a cut file (`prefmpc repair` completes it).
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Sequence
from io import StringIO
from pathlib import Path
from types import TracebackType
from typing import Any, Self

from mcap.well_known import MessageEncoding, Profile, SchemaEncoding
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

from prefmpc_bringup.typestore import prefmpc_typestore, rosbags_type

METADATA_VERSION = 9
LIBRARY = f"prefmpc_bringup bag_writer; {LIBRARY_IDENTIFIER}"


def _yaml_text(data: Any) -> str:
    """YAML as rosbags writes it (ruamel safe dumper, block style)."""
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    stream = StringIO()
    yaml.dump(data, stream)
    return stream.getvalue()


class BagWriteError(OSError):
    """The bag cannot be written (a full disk, a read-only file system): `cannot write FILE:
    REASON`, with the errno of the OSError that stopped it."""

    def __init__(self, path: Path, error: OSError) -> None:
        reason = error.strerror or str(error)
        super().__init__(error.errno, f"cannot write {path}: {reason}")
        self.path = path
        self.reason = reason

    def __str__(self) -> str:
        return str(self.strerror)


def type_hash(ros_type: str, store: Typestore) -> str:
    """RIHS01 hash of a message type, or "" for service types.

    rosbags hashes a service's types under its own names (`pkg/srv/msg/X`), which gives a hash
    different from ROS's (checked against rclpy's endpoint info); an empty hash is what rosbag2
    writes when it knows none, so callers that have ROS's hash pass it instead.
    """
    return "" if "/srv/" in ros_type else store.hash_rihs01(rosbags_type(ros_type))


class BagWriter:
    """Writes one rosbag2 folder; `add_topic` once per topic, then `write`, then `close`."""

    def __init__(
        self,
        folder: str | os.PathLike[str],
        *,
        flush_period: float = 0.5,
        typestore: Typestore | None = None,
    ) -> None:
        self.folder = Path(folder)
        if self.folder.exists() and (not self.folder.is_dir() or any(self.folder.iterdir())):
            raise FileExistsError(f"{self.folder} exists and is not empty: not overwriting it")
        self.folder.mkdir(parents=True, exist_ok=True)
        self.flush_period = flush_period
        self.store = typestore or prefmpc_typestore()
        self.path = self.folder / f"{self.folder.name}_0.mcap"
        self._file = self.path.open("xb")
        self._mcap = Writer(self._file, compression=CompressionType.ZSTD)
        self._mcap.start(profile=Profile.ROS2, library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._topics: dict[int, dict[str, Any]] = {}  # channel id -> topic_metadata
        self._counts: dict[int, int] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._last_flush = time.monotonic()
        self.closed = False
        self.error: BagWriteError | None = None  # set once, by the first write that failed
        self._sync_wanted = threading.Event()
        self._syncer = threading.Thread(target=self._sync_loop, name="bag-fsync", daemon=True)
        self._syncer.start()

    def add_topic(
        self,
        topic: str,
        ros_type: str,
        offered_qos_profiles: Sequence[Qos] = (),
        topic_type_hash: str | None = None,
    ) -> int:
        """Register a topic of a ROS type (`pkg/msg/X`, `pkg/srv/X_Event`); return its channel id.

        `offered_qos_profiles` are the publishers' QoS (what a player offers on replay);
        `topic_type_hash` (ROS's, from the publisher's endpoint info) defaults to `type_hash()`.
        A service type's hash goes into the MCAP channel only: rosbags' AnyReader re-hashes every
        `type_description_hash` of metadata.yaml under its own type names and fails on service
        types, so metadata.yaml leaves it empty for them.
        """
        self._check()
        try:
            return self._add_topic(topic, ros_type, offered_qos_profiles, topic_type_hash)
        except OSError as error:
            raise self._failed(error) from error

    def _add_topic(
        self,
        topic: str,
        ros_type: str,
        offered_qos_profiles: Sequence[Qos],
        topic_type_hash: str | None,
    ) -> int:
        if ros_type not in self._schemas:
            msgdef, _ = self.store.generate_msgdef(rosbags_type(ros_type), ros_version=2)
            self._schemas[ros_type] = self._mcap.register_schema(
                name=ros_type, encoding=SchemaEncoding.ROS2, data=msgdef.encode()
            )
        if topic_type_hash is None:
            topic_type_hash = type_hash(ros_type, self.store)
        qos = dump_qos_v9(list(offered_qos_profiles))
        channel_id = self._mcap.register_channel(
            topic=topic,
            message_encoding=MessageEncoding.CDR,
            schema_id=self._schemas[ros_type],
            metadata={
                "offered_qos_profiles": _yaml_text(qos).strip(),
                "topic_type_hash": topic_type_hash,
            },
        )
        self._topics[channel_id] = {
            "name": topic,
            "type": ros_type,
            "serialization_format": MessageEncoding.CDR,
            "offered_qos_profiles": qos,
            "type_description_hash": "" if "/srv/" in ros_type else topic_type_hash,
        }
        self._counts[channel_id] = 0
        return channel_id

    def write(
        self,
        channel_id: int,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one CDR message; flush when the last flush is `flush_period` old.
        `BagWriteError` once the file cannot be written."""
        self._check()
        try:
            self._mcap.add_message(
                channel_id=channel_id,
                log_time=log_time_ns,
                data=data,
                publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                sequence=self._counts[channel_id],
            )
        except OSError as error:
            raise self._failed(error) from error
        self._counts[channel_id] += 1
        self._start_ns = log_time_ns if self._start_ns is None else min(self._start_ns, log_time_ns)
        self._end_ns = max(self._end_ns, log_time_ns)
        if time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

    def flush(self) -> None:
        """Close the current chunk and write it to the OS: a kill after this loses none of it;
        the fsync follows in the background. `BagWriteError` once the file cannot be written."""
        self._check()
        try:
            self._mcap.flush()
        except OSError as error:
            raise self._failed(error) from error
        self._sync_wanted.set()
        self._last_flush = time.monotonic()

    def _sync_loop(self) -> None:
        fd = self._file.fileno()
        while True:
            self._sync_wanted.wait()
            if self.closed:
                return
            self._sync_wanted.clear()  # before the fsync: a later flush asks for another one
            try:
                os.fsync(fd)
            except OSError as error:  # the next write or flush raises it
                self._failed(error)
                return

    def _failed(self, error: OSError) -> BagWriteError:
        """Keep the first error: from now on the file is not written any more."""
        if self.error is None:
            self.error = BagWriteError(self.path, error)
        return self.error

    def _check(self) -> None:
        if self.error is not None:
            raise self.error

    def metadata(self) -> dict[str, Any]:
        """The `rosbag2_bagfile_information` of metadata.yaml, as rosbags writes version 9."""
        start = self._start_ns or 0
        duration = self._end_ns - start if self._start_ns is not None else 0
        count = sum(self._counts.values())
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "relative_file_paths": [self.path.name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": [
                {"topic_metadata": topic, "message_count": self._counts[channel_id]}
                for channel_id, topic in self._topics.items()
            ],
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": self.path.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
            "custom_data": None,
            "ros_distro": "jazzy",
        }

    def close(self) -> None:
        """Write the summary (and rosbag2's metadata record) and metadata.yaml; idempotent.
        A failed writer (`error`) only releases its file, which stays cut where it failed."""
        if self.closed:
            return
        self.closed = True
        self._sync_wanted.set()
        self._syncer.join()
        if self.error is not None:
            self._release()
            return
        try:
            self._finish()
        except OSError as error:
            self._release()
            raise self._failed(error) from error

    def _release(self) -> None:
        """Close the file without writing what is still buffered (the disk refused it)."""
        with contextlib.suppress(OSError, ValueError):
            self._file.detach().close()  # the raw file: no buffer to flush

    def _finish(self) -> None:
        info = self.metadata()
        self._mcap.flush()
        # rosbag2 rebuilds a bag's metadata from this record when metadata.yaml is missing.
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": _yaml_text(info).strip()})
        self._mcap.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        tmp = self.folder / "metadata.yaml.tmp"
        tmp.write_text(_yaml_text({"rosbag2_bagfile_information": info}), "utf8")
        tmp.replace(self.folder / "metadata.yaml")

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
