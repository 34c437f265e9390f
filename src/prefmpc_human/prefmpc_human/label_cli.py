"""`prefmpc label`: answer a pending query from the shell, as `ros2 service call` would.

`prefmpc label QUERY_ID first|second|tie|skip [--comment TEXT]` calls /prefmpc/answer and
exits 0 when the answer was stored, 1 with the reason when it was refused, 2 when no human node
answered within --timeout. `prefmpc label --withdraw QUERY_ID [--comment TEXT]` takes an answer
back through /prefmpc/withdraw (the learner's), with the same exit codes. `prefmpc label --list`
prints the pending queries and the answers that stand: the latest PendingSet on
/prefmpc/pending (latched), which is the whole current set.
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
from prefmpc_msgs.srv import Answer, Withdraw


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--list", action="store_true", help="print the pending queries and the standing answers"
    )
    parser.add_argument(
        "--withdraw", metavar="QUERY_ID", help="take back the answer to QUERY_ID (asked again)"
    )
    parser.add_argument("query_id", nargs="?", help="id of the query (see --list)")
    parser.add_argument("choice", nargs="?", choices=CHOICES, help="the preferred trajectory")
    parser.add_argument("--comment", default="", help="free text stored with the answer")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to wait [10]")


def main(args: argparse.Namespace) -> int:
    if not (args.list or args.withdraw) and (args.query_id is None or args.choice is None):
        print("prefmpc label: give QUERY_ID and a choice, --withdraw or --list", file=sys.stderr)
        return 2
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    node = Node("prefmpc_label", context=context)
    executor.add_node(node)
    try:
        if args.list:
            return list_pending(executor, node, args.timeout)
        return withdraw(executor, node, args) if args.withdraw else answer(executor, node, args)
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown()
        rclpy.shutdown(context=context)


def call(executor: SingleThreadedExecutor, node: Node, kind, service: str, request, timeout):
    """The reply of `service` to `request`, or None (said on stderr) when none came in time."""
    client = node.create_client(kind, service)
    if not client.wait_for_service(timeout_sec=timeout):
        print(f"no node serves {service}", file=sys.stderr)
        return None
    future = client.call_async(request)
    executor.spin_until_future_complete(future, timeout_sec=timeout)
    if not future.done():
        print(f"no reply from {service} within {timeout} s", file=sys.stderr)
        return None
    return future.result()


def answer(executor: SingleThreadedExecutor, node: Node, args: argparse.Namespace) -> int:
    request = Answer.Request(
        query_id=args.query_id, choice=CHOICES.index(args.choice), comment=args.comment
    )
    reply = call(executor, node, Answer, names.ANSWER_SERVICE, request, args.timeout)
    if reply is None:
        return 2
    if not reply.accepted:
        print(f"refused: {reply.reason}", file=sys.stderr)
        return 1
    print(f"stored: {args.query_id} {args.choice}")
    return 0


def withdraw(executor: SingleThreadedExecutor, node: Node, args: argparse.Namespace) -> int:
    request = Withdraw.Request(
        query_id=args.withdraw, comment=args.comment, requested_by="human:cli"
    )
    reply = call(executor, node, Withdraw, names.WITHDRAW_SERVICE, request, args.timeout)
    if reply is None:
        return 2
    if not reply.accepted:
        print(f"refused: {reply.reason}", file=sys.stderr)
        return 1
    print(f"withdrawn: {args.withdraw}; its pair is asked again as {reply.requery_id}")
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
    if latest.answered_ids:
        print(f"answers that stand (newest last; --withdraw takes one back): "
              f"{' '.join(latest.answered_ids)}")  # fmt: skip
    return 0
