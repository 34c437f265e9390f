"""`prefmpc label`: answer a pending query from the shell, as `ros2 service call` would.

`prefmpc label QUERY_ID first|second|tie|skip [--comment TEXT]` calls /prefmpc/answer and
exits 0 when the answer was stored, 1 with the reason when it was refused, 2 when no human node
answered within --timeout. `prefmpc label --list` prints the pending queries: the latest
PendingSet on /prefmpc/pending (latched), which is the whole current set.
"""

from __future__ import annotations

import argparse
import sys

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from prefmpc_common import names, qos
from prefmpc_human.pending import CHOICES
from prefmpc_msgs.msg import PendingSet
from prefmpc_msgs.srv import Answer


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--list", action="store_true", help="print the pending queries")
    parser.add_argument("query_id", nargs="?", help="id of the query (see --list)")
    parser.add_argument("choice", nargs="?", choices=CHOICES, help="the preferred trajectory")
    parser.add_argument("--comment", default="", help="free text stored with the answer")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to wait [10]")


def main(args: argparse.Namespace) -> int:
    if not args.list and (args.query_id is None or args.choice is None):
        print("prefmpc label: give QUERY_ID and a choice, or --list", file=sys.stderr)
        return 2
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    node = Node("prefmpc_label", context=context)
    executor.add_node(node)
    try:
        return (
            list_pending(executor, node, args.timeout)
            if args.list
            else answer(executor, node, args)
        )
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.shutdown(context=context)


def answer(executor: SingleThreadedExecutor, node: Node, args: argparse.Namespace) -> int:
    client = node.create_client(Answer, names.ANSWER_SERVICE)
    if not client.wait_for_service(timeout_sec=args.timeout):
        print(f"no human node serves {names.ANSWER_SERVICE}", file=sys.stderr)
        return 2
    request = Answer.Request(
        query_id=args.query_id, choice=CHOICES.index(args.choice), comment=args.comment
    )
    future = client.call_async(request)
    executor.spin_until_future_complete(future, timeout_sec=args.timeout)
    if not future.done():
        print(f"no reply from {names.ANSWER_SERVICE} within {args.timeout} s", file=sys.stderr)
        return 2
    reply = future.result()
    if not reply.accepted:
        print(f"refused: {reply.reason}", file=sys.stderr)
        return 1
    print(f"stored: {args.query_id} {args.choice}")
    return 0


def list_pending(executor: SingleThreadedExecutor, node: Node, timeout: float) -> int:
    """Print the current pending set: the first (latched) message is the whole of it."""
    seen: list[PendingSet] = []
    node.create_subscription(PendingSet, names.PENDING_TOPIC, seen.append, qos.PENDING_QOS)
    clock = node.get_clock()
    deadline = clock.now().nanoseconds + timeout * 1e9
    while not seen and clock.now().nanoseconds < deadline:
        executor.spin_once(timeout_sec=0.05)
    if not seen:
        print(f"nothing on {names.PENDING_TOPIC} within {timeout} s", file=sys.stderr)
        return 2
    latest = seen[-1]
    print(
        f"{latest.pending_count} pending, {latest.answered_count} answered, "
        f"{latest.skip_count} skipped"
    )
    for msg in latest.queries:
        print(f"{msg.query_id}\t{msg.first.controller} vs {msg.second.controller}")
    return 0
