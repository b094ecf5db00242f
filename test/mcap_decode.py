"""
The independent reader of the bag tests: ``mcap`` with ``mcap_ros2``'s CDR decoder.

Uses ``make_reader(..., decoder_factories=[DecoderFactory()])``, the API that replaces the
deprecated ``mcap_ros2.reader`` module; nothing here shares code with rosbags.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

from mcap.reader import make_reader
from mcap.records import Channel, Schema
from mcap_ros2.decoder import DecoderFactory


@dataclass(frozen=True)
class Decoded:
    """One decoded message: its schema, channel, log time (ns) and ROS message object."""

    schema: Schema
    channel: Channel
    log_time_ns: int
    ros_msg: Any


def read_ros2_messages(path: Path | str, topics: Iterable[str] | None = None) -> list[Decoded]:
    """Return every message of an MCAP file (optionally of ``topics``), in log-time order."""
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [Decoded(schema, channel, message.log_time, ros_msg)
                for schema, channel, message, ros_msg in reader.iter_decoded_messages(
                    topics=list(topics) if topics is not None else None, log_time_order=True)]
