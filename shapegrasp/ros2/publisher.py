"""ROS 2 publishers on a Zenoh session, as rmw_zenoh makes them: no bridge, no ROS install.

One node (`shapegrasp` by default) with a publisher per topic of `ROS_TOPICS`. Each is
announced by its liveliness token, so `ros2 topic list`, RViz 2 and Foxglove find it through
rmw_zenoh's router; each sample is the message's CDR with the rmw attachment::

    with RosPublisher(node.session, domain_id=0) as ros:
        ros.publish(EVENTS, cdr(std_msgs_string), time.time_ns())
"""

from __future__ import annotations

import threading

import zenoh

from shapegrasp.ros2.names import (
    ROS_TOPICS,
    RosTopic,
    attachment,
    gid,
    node_token,
    publisher_token,
)

NODE_NAME = "shapegrasp"
NODE_ID = 0


class RosPublisher:
    """A ROS 2 node that publishes `topics` on `session` in `domain_id`."""

    def __init__(
        self,
        session: zenoh.Session,
        domain_id: int = 0,
        node_name: str = NODE_NAME,
        topics: tuple[RosTopic, ...] = ROS_TOPICS,
    ) -> None:
        zid = str(session.info.zid())
        self.domain_id = domain_id
        self._lock = threading.Lock()
        self._tokens: list[zenoh.LivelinessToken] = []
        self._publishers: dict[str, tuple[zenoh.Publisher, bytes]] = {}
        self._sequence: dict[str, int] = {}
        try:
            node = node_token(domain_id, zid, NODE_ID, node_name)
            self._tokens.append(session.liveliness().declare_token(node))
            for entity_id, topic in enumerate(topics, start=NODE_ID + 1):
                token = publisher_token(domain_id, zid, NODE_ID, entity_id, node_name, topic)
                self._tokens.append(session.liveliness().declare_token(token))
                publisher = session.declare_publisher(topic.key(domain_id))
                self._publishers[topic.name] = (publisher, gid(token))
                self._sequence[topic.name] = 0
        except zenoh.ZError:
            self.close()
            raise

    def __enter__(self) -> RosPublisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def publish(self, topic: RosTopic, data: bytes, stamp_ns: int) -> None:
        """Put one message, its CDR `data`, with the rmw attachment; nothing once closed."""
        with self._lock:
            if topic.name not in self._publishers:
                return
            publisher, publisher_gid = self._publishers[topic.name]
            self._sequence[topic.name] += 1
            sequence = self._sequence[topic.name]
            publisher.put(data, attachment=attachment(sequence, stamp_ns, publisher_gid))

    def close(self) -> None:
        with self._lock:
            entities = [p for p, _ in self._publishers.values()] + self._tokens
            self._publishers, self._tokens = {}, []
        for entity in entities:
            entity.undeclare()
