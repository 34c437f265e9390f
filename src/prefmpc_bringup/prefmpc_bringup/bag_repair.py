"""One complete recording from bags that a killed recorder left behind.

A SIGKILLed recorder leaves an .mcap file without summary and a folder without metadata.yaml
(see `bag_writer`): prefmpc's reader reads it, truncated, but rosbags' AnyReader refuses it.
`merge` reads every message of one or more bag folders linearly (up to the cut of a killed
file) and writes them, with their channels' QoS and type hashes, into one new complete rosbag2
folder through `BagWriter`. `prefmpc run --processes` does it at the end of a run whose recorder
was restarted (OUT/bag, OUT/bag.restart1, ... become one OUT/bag; the parts move to
OUT/bag.parts/); `prefmpc repair BAG...` does it by hand.
"""

from __future__ import annotations

import argparse
import shutil
import struct
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from rosbags.rosbag2.metadata import parse_qos

from prefmpc_bringup.bag_writer import BagWriter


@dataclass
class Merged:
    """What `merge` wrote: messages per topic, and the files that ended at a cut."""

    messages: dict[str, int] = field(default_factory=dict)
    truncated: list[Path] = field(default_factory=list)


def merge(parts: list[Path], dest: Path) -> Merged:
    """Every message of the bag folders (or .mcap files) `parts`, in order, into the new
    complete rosbag2 folder `dest`."""
    result = Merged()
    channels: dict[str, int] = {}
    with BagWriter(dest) as writer:
        for part in parts:
            files = [part] if part.is_file() else sorted(part.glob("*.mcap"))
            for file in files:
                with file.open("rb") as f:
                    try:
                        for schema, channel, message in NonSeekingReader(f).iter_messages(
                            log_time_order=False
                        ):
                            if channel.topic not in channels:
                                if schema is None:  # a ROS 2 bag's every channel has a type
                                    raise ValueError(f"{file}: {channel.topic} has no schema")
                                metadata = channel.metadata
                                channels[channel.topic] = writer.add_topic(
                                    channel.topic,
                                    schema.name,
                                    parse_qos(metadata.get("offered_qos_profiles", "")),
                                    metadata.get("topic_type_hash") or None,
                                )
                                result.messages[channel.topic] = 0
                            writer.write(
                                channels[channel.topic],
                                message.data,
                                message.log_time,
                                message.publish_time,
                            )
                            result.messages[channel.topic] += 1
                    except (McapError, struct.error):  # the cut of a killed writer
                        result.truncated.append(file)
    return result


def merge_in_place(bag: Path, parts: list[Path]) -> Merged:
    """Make `bag` the one complete recording of `parts` (the first of which is `bag` itself);
    the parts are kept in `bag`.parts/."""
    merged = bag.with_name(bag.name + ".merged")
    result = merge(parts, merged)
    keep = bag.with_name(bag.name + ".parts")
    keep.mkdir(exist_ok=True)
    for part in parts:
        shutil.move(str(part), str(keep / part.name))
    merged.rename(bag)
    return result


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bags", type=Path, nargs="+", help="bag folders or .mcap files, in order")
    parser.add_argument("--out", type=Path, required=True, help="the new bag folder")


def main(args: argparse.Namespace) -> int:
    if args.out.exists():
        print(f"prefmpc repair: {args.out} exists; choose a new --out")
        return 2
    result = merge(args.bags, args.out)
    cut = f"; cut by a kill: {', '.join(map(str, result.truncated))}" if result.truncated else ""
    print(f"{sum(result.messages.values())} messages on {len(result.messages)} topics{cut}")
    print(f"recording: {args.out}")
    return 0
