"""A run as an MCAP file with ROS 2 messages: what Foxglove opens and `ros2 bag play` plays.

The `mcap` library writes the file (profile `ros2`); each topic of `ROS_TOPICS` is a channel
with `cdr` messages whose schema is the `ros2msg` definition rosbags generates::

    with McapRecording(folder / "run.mcap") as recording:
        recording.write(EVENTS, cdr(std_msgs_string), time.time_ns())
"""

from __future__ import annotations

import threading
from pathlib import Path

from mcap.writer import CompressionType, Writer

from shapegrasp.ros2.names import ROS_TOPICS, RosTopic, typestore

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"


def unfinished(path: Path) -> Path:
    """Where the recording of `path` is written until it is finished."""
    return path.with_name(path.name + ".part")


class McapRecording:
    """One MCAP file, written as `unfinished(path)` and renamed to `path` once `close` has
    written its summary: a file at `path` is always whole. Thread-safe."""

    def __init__(self, path: Path, topics: tuple[RosTopic, ...] = ROS_TOPICS) -> None:
        self.path = path
        self._file = unfinished(path).open("wb")
        try:
            self._writer = Writer(self._file, compression=CompressionType.LZ4)
            self._writer.start(profile=PROFILE, library="shapegrasp")
            self._channels: dict[str, int] = {}
            self._sequence: dict[str, int] = {}
            for topic in topics:
                definition, _ = typestore().generate_msgdef(topic.msgtype, ros_version=2)
                schema = self._writer.register_schema(
                    name=topic.msgtype, encoding=SCHEMA_ENCODING, data=definition.encode()
                )
                self._channels[topic.name] = self._writer.register_channel(
                    topic=topic.name, message_encoding=MESSAGE_ENCODING, schema_id=schema
                )
                self._sequence[topic.name] = 0
        except Exception:
            self._file.close()
            raise
        self._lock = threading.Lock()
        self._closed = False

    def __enter__(self) -> McapRecording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def write(self, topic: RosTopic, data: bytes, stamp_ns: int) -> None:
        """Add one message, its CDR `data`, at `stamp_ns`."""
        with self._lock:
            if self._closed:
                return
            self._sequence[topic.name] += 1
            self._writer.add_message(
                channel_id=self._channels[topic.name],
                log_time=stamp_ns,
                publish_time=stamp_ns,
                sequence=self._sequence[topic.name],
                data=data,
            )

    def close(self) -> None:
        """Write the summary (the index readers seek by), close the file and give it its
        name."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.finish()
            finally:
                self._file.close()
            unfinished(self.path).replace(self.path)
