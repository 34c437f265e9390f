"""The prefmpc graph on a native ROS 2 Jazzy install: plant, MPC, oracle (or human), recorder,
learner, all with the bringup's config/graph.yaml; the run ends when the learner exits.

    ros2 launch prefmpc_bringup graph.launch.py strategy:=qs iterations:=20 out:=/tmp/run
    ros2 launch prefmpc_bringup graph.launch.py labeler:=human record:=ros2bag
    ros2 launch prefmpc_bringup graph.launch.py out:=/tmp/run resume:=true   # learner died
    ros2 launch prefmpc_bringup graph.launch.py plant:=cartpole
    ros2 launch prefmpc_bringup graph.launch.py plant:=my_pkg.plants:make external_plant:=true

plant:= names the plant for every node (a registered name, a YAML file of a linear model or
package.module:factory, as `prefmpc run --plant`), with its learning defaults (horizon,
n_steps, eps, c0_log10_range) for what the other arguments leave open. external_plant:=true
starts no plant node: yours serves /plant/state, /plant/reset and /plant/episode
(docs/plants.md, "A plant behind ROS (external plants)"); plant:= then names its linear
model for the MPC.

record:=recorder (default) uses prefmpc's recorder node; record:=ros2bag runs
`ros2 bag record -s mcap` on the same topics instead; record:=none records nothing.

Supervision: the plant, MPC and oracle or human respawn after `respawn_delay` (1 s) when they
die, at most `max_restarts` (3) times each; the MPC gets the latched theta back, the learner
reruns the episode it lost and resends a lost query. One exit more, or any exit of the learner
(done, failed or killed), the recorder or `ros2 bag record` (neither can reopen its bag folder),
shuts the launch down with the reason (OnProcessExit on every process). resume:=true continues
a run whose learner died, from OUT/labels.jsonl.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    ExecuteProcess,
    LogInfo,
    OpaqueFunction,
    RegisterEventHandler,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from prefmpc_bringup.launch_args import graph_overrides, learner_arguments, ros2bag_command


def shutdown_after(name: str, restarts: int):
    """An OnProcessExit callback: shut the launch down at the exit after `restarts` respawns."""
    exits = [0]

    def on_exit(event, context):
        if getattr(context, "is_shutdown", False):
            return None  # stopped by the shutdown itself
        exits[0] += 1
        if exits[0] <= restarts:
            return [
                LogInfo(msg=f"{name} exited ({event.returncode}); respawn {exits[0]}/{restarts}")
            ]
        reason = f"{name} exited ({event.returncode})" + (
            f" after {restarts} respawns" if restarts else ""
        )
        return [LogInfo(msg=f"shutting down: {reason}"), EmitEvent(event=Shutdown(reason=reason))]

    return on_exit


def nodes(context):
    graph_yaml = Path(get_package_share_directory("prefmpc_bringup")) / "config" / "graph.yaml"
    arg = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    given = {name: arg(name) for name, _ in learner_arguments()}
    # a shared value (and the plant's model and defaults): for every node
    everyone, own = graph_overrides(given, arg("plant"), graph_yaml)
    params = [str(graph_yaml), everyone]
    out = Path(arg("out"))
    labeler = arg("labeler")
    restarts, delay = int(arg("max_restarts")), float(arg("respawn_delay"))
    respawned = {"respawn": restarts > 0, "respawn_delay": delay, "respawn_max_retries": restarts}
    learner = Node(
        package="prefmpc_learner",
        executable="learner",
        name="learner",
        parameters=[
            *params,
            {
                **own,
                "output_dir": str(out),
                "theta_subscribers": 1 if arg("record") == "none" else 2,
                "resume": arg("resume").lower() in ("true", "1"),
            },
        ],
    )
    supervised = [  # (name, action): respawned, then the launch ends
        ("mpc", Node(package="prefmpc_mpc", executable="mpc", name="mpc", parameters=params,
                     **respawned)),
    ]  # fmt: skip
    if arg("external_plant").lower() not in ("true", "1"):
        plant = Node(package="prefmpc_plant", executable="plant", name="plant",
                     parameters=params, **respawned)  # fmt: skip
        supervised.insert(0, ("plant", plant))
    if labeler == "human":
        store = {"store": str(out / "human_queries.jsonl")}
        human = Node(package="prefmpc_human", executable="human", name="human",
                     parameters=[*params, store], **respawned)  # fmt: skip
        supervised.append(("human", human))
    else:
        oracle = Node(package="prefmpc_learner", executable="oracle", name="oracle",
                      parameters=params, **respawned)  # fmt: skip
        supervised.append(("oracle", oracle))
    required = [("learner", learner)]  # its exit ends the launch: done, failed or killed
    # A recorder cannot reopen its bag folder, nor `ros2 bag record` (it refuses an existing
    # one): not respawned, their exit ends the launch (prefmpc run restarts the recorder into
    # OUT/bag.restart<N>).
    if arg("record") == "recorder":
        recorder = Node(package="prefmpc_bringup", executable="recorder", name="recorder",
                        parameters=[*params, {"output": str(out / "bag")}])  # fmt: skip
        required.append(("recorder", recorder))
    elif arg("record") == "ros2bag":
        bag = ros2bag_command(out / "bag")
        required.append(("ros2 bag record", ExecuteProcess(cmd=bag)))
    actions = []
    for group, allowed in ((supervised, restarts), (required, 0)):
        for name, action in group:
            actions.append(action)
            on_exit = shutdown_after(name, allowed)
            actions.append(
                RegisterEventHandler(OnProcessExit(target_action=action, on_exit=on_exit))
            )
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            *(
                DeclareLaunchArgument(name, default_value="", description=text)
                for name, text in learner_arguments()
            ),
            DeclareLaunchArgument("out", default_value="out/run"),
            DeclareLaunchArgument(
                "plant", default_value="", description="every node's plant ['' = graph.yaml's]"
            ),
            DeclareLaunchArgument(
                "external_plant", default_value="false", description="start no plant node"
            ),
            DeclareLaunchArgument("labeler", default_value="oracle"),
            DeclareLaunchArgument("record", default_value="recorder"),
            DeclareLaunchArgument("resume", default_value="false"),
            DeclareLaunchArgument("max_restarts", default_value="3"),
            DeclareLaunchArgument("respawn_delay", default_value="1.0"),
            OpaqueFunction(function=nodes),
        ]
    )
