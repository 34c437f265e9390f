"""Start the prefmpc graph, one AL run, recorded: all nodes on one executor, or one process each.

Both ways load the same parameter file (`config/graph.yaml`, or the user's) into every node and
apply the same overrides, so a run is the same graph either way; only the transport differs.
"""

from __future__ import annotations

import contextlib
import gc
import importlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.task import Future

from prefmpc_bringup.bag_writer import BagWriteError
from prefmpc_bringup.params_file import ALL_NODES, default_params_file
from prefmpc_bringup.recorder_node import EXIT_CANNOT_WRITE, STOPPED
from prefmpc_common import names, qos
from prefmpc_common.node import GraphNode, plain_value
from prefmpc_msgs.msg import LearnerStatus

if TYPE_CHECKING:
    from prefmpc_learner.learner_node import LearnerNode

FINAL_SPIN = 0.5  # s the graph keeps running after the learner finished, for the recorder
RESTART_DELAY = 0.5  # s before a node that died is started again (--processes)
TYPE_DESCRIPTION_PARAM = "start_type_description_service"  # rclpy's switch of that service
# node name -> its class, for running it in this process
NODE_CLASSES = {
    "plant": "prefmpc_plant.plant_node:PlantNode",
    "mpc": "prefmpc_mpc.mpc_node:MPCNode",
    "oracle": "prefmpc_learner.oracle_node:OracleNode",
    "recorder": "prefmpc_bringup.recorder_node:Recorder",
    "learner": "prefmpc_learner.learner_node:LearnerNode",
}
# node name -> (package, executable) as `ros2 run` knows them
EXECUTABLES = {
    "plant": ("prefmpc_plant", "plant"),
    "mpc": ("prefmpc_mpc", "mpc"),
    "oracle": ("prefmpc_learner", "oracle"),
    "recorder": ("prefmpc_bringup", "recorder"),
    "learner": ("prefmpc_learner", "learner"),
    "human": ("prefmpc_human", "human"),
}
# Nodes that always run in a process of their own: the human node answers /prefmpc/compare with
# an async handler that waits for a person, which needs a SingleThreadedExecutor of its own.
OWN_PROCESS = ("human",)


@dataclass
class RunSettings:
    """What `prefmpc run` starts: the nodes' parameters and where the results go."""

    out: Path
    params_file: Path = field(default_factory=default_params_file)
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    labeler: str = "oracle"
    record: bool = True
    executor: str = "single"
    max_restarts: int = 3
    """--processes: restarts of each node in a run (a learner only when killed by a signal, then
    with ``resume``); one more exit ends the run with the reason. 0: the first exit does."""
    external_plant: bool = False
    """Start no plant node: a process of the user's serves the plant's topics and reset
    (docs/plants.md); the other nodes are the same."""
    parameter_services: bool = False
    """One-process mode: give each node rclpy's six parameter services (``ros2 param``) and its
    type-description service (``~/get_type_description``). Off by default: the nodes read their
    parameters once at start, and every service is one more entity in the wait set that the one
    executor rebuilds on each of its ~2 waits per lockstep tick (36 parameter services cost
    about a fifth of the tick rate; docs/graph.md, docs/benchmarks.md). Nodes run with
    ``--processes`` or by the launch file always have them."""

    @property
    def nodes(self) -> list[str]:
        names = ["mpc", self.labeler] if self.external_plant else ["plant", "mpc", self.labeler]
        return [*names, "recorder", "learner"] if self.record else [*names, "learner"]

    def parameters(self, node: str) -> dict[str, Any]:
        """Overrides of one node: the run's output folders, then the user's (for every node,
        then for this one)."""
        learner = {"output_dir": str(self.out), "theta_subscribers": 2 if self.record else 1}
        human = {
            "store": str(self.out / "human_queries.jsonl"),
            # the page names the recording at the run's end (a resumed run's is its own folder)
            "recording": str(self.overrides.get("recorder", {}).get("output", self.bag))
            if self.record
            else "",
        }
        own: dict[str, dict[str, Any]] = {
            "learner": learner,
            "recorder": {"output": str(self.bag)},
            "human": human,
        }
        return {
            **own.get(node, {}),
            **self.overrides.get(ALL_NODES, {}),
            **self.overrides.get(node, {}),
        }

    @property
    def bag(self) -> Path:
        return self.out / "bag"

    @property
    def summary_path(self) -> Path:
        return self.out / "summary.json"


class StorageError(RuntimeError):
    """The recording cannot be written (a full disk, a read-only folder): the run ends at once,
    not restarted; `prefmpc run` exits EXIT_CANNOT_WRITE with this message."""


def storage_failure(settings: RunSettings, reason: str, bag: Path) -> StorageError:
    """What ended the run, where, and what of it is kept."""
    labels = settings.out / "labels.jsonl"
    count = len(labels.read_bytes().splitlines()) if labels.exists() else 0
    return StorageError(
        f"the disk is full or not writable: the recorder {reason}; the run ended. What it "
        f"wrote so far is kept: {count} labels in {labels} ({settings.summary_path.name} is "
        f"written at a run's end), the bag up to its last flush in {bag} (complete it with: "
        f"prefmpc repair {bag})"
    )


def _recorder_reason(settings: RunSettings, code: int) -> str:
    """The reason in the recorder's error line (`recording stopped: cannot write F: R`)."""
    log = settings.out / "logs" / "recorder.log"
    with contextlib.suppress(OSError):
        for line in reversed(log.read_text(errors="replace").splitlines()):
            if STOPPED in line:
                return line.split(STOPPED, 1)[1].split(" (the disk is full", 1)[0]
    return f"exited (code {code}) without saying why; see {log}"


class StatusMonitor(GraphNode):
    """Calls `on_status` for every /learner/status message (progress for the command line)."""

    def __init__(self, on_status: Callable[[LearnerStatus], None], **kwargs) -> None:
        super().__init__("prefmpc_monitor", **kwargs)
        self.create_subscription(
            LearnerStatus, names.LEARNER_STATUS_TOPIC, on_status, qos.STREAM_QOS
        )


def _node_class(name: str) -> Callable[..., GraphNode]:
    """The node class of `name`, imported only when that node runs in this process."""
    module, _, cls = NODE_CLASSES[name].partition(":")
    return getattr(importlib.import_module(module), cls)


def make_executor(kind: str, context: Context):
    """rclpy's EventsExecutor ("events", several times faster per callback) or its
    SingleThreadedExecutor ("single")."""
    if kind == "events":
        return EventsExecutor(context=context)
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"executor must be 'events' or 'single', got {kind!r}")


def run_in_process(settings: RunSettings, on_status: Callable[[LearnerStatus], None]) -> dict:
    """Every node on one executor in this process; returns the summary."""
    settings.out.mkdir(parents=True, exist_ok=True)
    context = Context()
    rclpy.init(context=context)
    executor = make_executor(settings.executor, context)
    nodes: list[GraphNode] = []
    helpers: dict[str, subprocess.Popen] = {}
    try:
        cli_args = ["--ros-args", "--params-file", str(settings.params_file)]
        services = settings.parameter_services
        no_type_service = [] if services else [Parameter(TYPE_DESCRIPTION_PARAM, value=False)]
        for name in settings.nodes:
            if name in OWN_PROCESS:
                helpers[name] = start_process(settings, name)
                continue
            overrides = [Parameter(k, value=v) for k, v in settings.parameters(name).items()]
            node = _node_class(name)(
                context=context,
                cli_args=cli_args,
                parameter_overrides=overrides + no_type_service,
                start_parameter_services=services,
            )
            nodes.append(node)
            executor.add_node(node)
        monitor = StatusMonitor(
            on_status,
            context=context,
            parameter_overrides=[Parameter(TYPE_DESCRIPTION_PARAM, value=False)],
            start_parameter_services=False,
        )
        nodes.append(monitor)
        executor.add_node(monitor)
        # What exists now (modules: JAX alone makes ~150k objects; the nodes) lives for the
        # whole run: out of the collector's sight, a full collection no longer stalls the
        # lockstep loop (~80 ms each, every few thousand ticks).
        gc.collect()
        gc.freeze()
        learner = cast("LearnerNode", next(n for n in nodes if n.get_name() == "learner"))
        try:
            executor.spin_until_future_complete(learner.done)
            # Let the recorder take the learner's last status and theta before the bag closes.
            executor.spin_until_future_complete(Future(), timeout_sec=FINAL_SPIN)
        except BagWriteError as error:  # the recorder said why and stopped recording
            raise storage_failure(settings, str(error), error.path.parent) from None
        summary = learner.done.result()
        used = {n.get_name(): n.parameter_values() for n in nodes if n is not monitor}
        alone = [name for name in settings.nodes if name in OWN_PROCESS]
        used.update(remote_parameters(executor, monitor, alone))
        return record_parameters(settings, summary, used)
    finally:
        gc.unfreeze()
        for node in reversed(nodes):  # the recorder closes its bag when destroyed
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.shutdown(context=context)
        stop_processes(helpers)


def record_parameters(
    settings: RunSettings, summary: dict[str, Any], used: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    """The summary with the parameters every node used (the learner's it wrote itself), also
    in summary.json."""
    summary["parameters"] = {**summary.get("parameters", {}), **used}
    settings.summary_path.write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
    return summary


def remote_parameters(
    executor: SingleThreadedExecutor, node: Node, names: list[str], timeout: float = 5.0
) -> dict[str, dict[str, Any]]:
    """The parameters of the nodes `names` in other processes, through their parameter
    services; a node that does not answer within `timeout` seconds is left out."""
    found = {}
    for name in names:
        client = AsyncParameterClient(node, name)
        if not client.wait_for_services(timeout_sec=timeout):
            continue
        listed = client.list_parameters()
        executor.spin_until_future_complete(listed, timeout_sec=timeout)
        if listed.result() is None:
            continue
        keys = sorted(listed.result().result.names)
        values = client.get_parameters(keys)
        executor.spin_until_future_complete(values, timeout_sec=timeout)
        if values.result() is not None:
            found[name] = {
                key: plain_value(parameter_value_to_python(value))
                for key, value in zip(keys, values.result().values, strict=True)
            }
    return found


def executable(name: str) -> Path:
    """The node's console script next to this interpreter (the venv's bin)."""
    return Path(sys.executable).with_name(EXECUTABLES[name][1])


def ros_args(settings: RunSettings, node: str) -> list[str]:
    args = ["--ros-args", "--params-file", str(settings.params_file)]
    for key, value in settings.parameters(node).items():
        args += ["-p", f"{key}:={json.dumps(value) if isinstance(value, str) else value}"]
    return args


def start_process(settings: RunSettings, name: str, mode: str = "w") -> subprocess.Popen:
    """Start one node through its executable; its output goes to <out>/logs/<name>.log
    (appended to with ``mode="a"``, as for a restart)."""
    logs = settings.out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    with (logs / f"{name}.log").open(mode) as log:
        return subprocess.Popen(
            [str(executable(name)), *ros_args(settings, name)],
            stdout=log,
            stderr=subprocess.STDOUT,
            env=os.environ.copy(),
        )


def restart(
    settings: RunSettings, name: str, dead: subprocess.Popen, restarts: dict[str, int]
) -> subprocess.Popen:
    """Start the node `name` that exited again (RuntimeError once it used its restarts). What
    it needs it gets back: the MPC the latched theta, the learner its durable labels (resume);
    the episode the plant lost and a label request lost by a labeller, the learner asks again.
    A restarted recorder writes a bag folder of its own, OUT/bag.restart<N>; the run's end
    merges them into one OUT/bag."""
    logs = settings.out / "logs"
    if restarts[name] >= settings.max_restarts:
        raise RuntimeError(
            f"node {name} exited (code {dead.returncode}) after {restarts[name]} restarts; "
            f"see {logs / name}.log"
        )
    restarts[name] += 1
    print(
        f"[supervisor] {name} exited (code {dead.returncode}); restart "
        f"{restarts[name]}/{settings.max_restarts}",
        flush=True,
    )
    if name == "learner":
        settings.overrides.setdefault("learner", {})["resume"] = True
    elif name == "recorder":
        output = settings.out / f"bag.restart{restarts[name]}"
        settings.overrides.setdefault("recorder", {})["output"] = str(output)
    time.sleep(RESTART_DELAY)
    return start_process(settings, name, mode="a")


def merge_recordings(settings: RunSettings, bag: Path, restarts: int) -> None:
    """The bags of a recorder (`bag`) and of its restarts as one complete `bag` (the parts go
    to `bag`.parts/)."""
    from prefmpc_bringup.bag_repair import merge_in_place

    parts = [bag, *(settings.out / f"bag.restart{n}" for n in range(1, restarts + 1))]
    try:
        merged = merge_in_place(bag, [p for p in parts if p.exists()])
    except Exception as exc:  # the parts stay as they are, each readable by prefmpc
        print(f"[supervisor] could not merge the recordings {parts}: {exc!r}", flush=True)
        return
    print(
        f"[supervisor] {len(parts)} recordings merged into {bag} "
        f"({sum(merged.messages.values())} messages; the parts in {bag}.parts)",
        flush=True,
    )


STOP_GRACE = {"recorder": 15.0}
"""Seconds a node gets to stop after SIGINT before it is killed: the recorder closes its bag;
the others hold nothing that is not already on disk (labels are written as they come), and a
rare node that misses its SIGINT must not hold up the end of a run (`STOP_GRACE_DEFAULT`)."""
STOP_GRACE_DEFAULT = 5.0


def stop_processes(processes: dict[str, subprocess.Popen]) -> None:
    """SIGINT to every node, then wait; kill what does not stop within its `STOP_GRACE`, and
    say which node that was."""
    for process in processes.values():
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    start = time.monotonic()
    for name, process in processes.items():
        grace = STOP_GRACE.get(name, STOP_GRACE_DEFAULT)
        try:
            process.wait(timeout=max(0.0, start + grace - time.monotonic()))
        except subprocess.TimeoutExpired:
            print(f"[supervisor] {name} did not stop within {grace:.0f} s of SIGINT: killed",
                  flush=True)  # fmt: skip
            process.kill()
            process.wait()


def run_in_processes(settings: RunSettings, on_status: Callable[[LearnerStatus], None]) -> dict:
    """Each node in its own OS process through its executable; returns the summary."""
    settings.out.mkdir(parents=True, exist_ok=True)
    processes: dict[str, subprocess.Popen] = {}
    restarts = dict.fromkeys(settings.nodes, 0)
    bag = Path(settings.parameters("recorder").get("output", settings.bag))  # before restarts
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    monitor = StatusMonitor(on_status, context=context)
    executor.add_node(monitor)
    try:
        for name in settings.nodes:
            processes[name] = start_process(settings, name)
        while True:
            executor.spin_once(timeout_sec=0.1)
            learner = processes["learner"]
            if learner.poll() is not None and learner.returncode >= 0:
                break  # done, or stopped on an error that a restart would repeat
            for name in [n for n, p in processes.items() if p.poll() is not None]:
                code = processes[name].returncode
                if name == "recorder" and code == EXIT_CANNOT_WRITE:  # a restart would repeat it
                    reason = _recorder_reason(settings, code)
                    output = Path(settings.parameters("recorder").get("output", settings.bag))
                    raise storage_failure(settings, reason, output)
                processes[name] = restart(settings, name, processes[name], restarts)
        if learner.returncode != 0:
            raise RuntimeError(
                f"the learner failed (exit {learner.returncode}); see {settings.out / 'logs'}"
            )
        others = [n for n in settings.nodes if n != "learner"]
        used = remote_parameters(executor, monitor, others)
        return record_parameters(settings, json.loads(settings.summary_path.read_text()), used)
    finally:
        stop_processes(processes)
        executor.remove_node(monitor)
        monitor.destroy_node()
        executor.shutdown()
        rclpy.shutdown(context=context)
        if restarts.get("recorder"):
            merge_recordings(settings, bag, restarts["recorder"])
