"""A rosbags type store that knows ROS 2 Jazzy and every prefmpc_msgs type, services included.

Recordings are written and read without ROS (rosbags and mcap), so the prefmpc types must be
registered from their .msg/.srv definitions. The definitions are read from the installed
`share/prefmpc_msgs` folder, found next to the installed `prefmpc_msgs` Python package (venv
and colcon install layouts alike) or through the ament index on a sourced native install.
"""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.msg import normalize_msgtype
from rosbags.typesys.store import Typestore

PACKAGE = "prefmpc_msgs"

# A service <srv> is recorded through its introspection topic, whose type is <srv>_Event.
_EVENT_TEMPLATE = """service_msgs/ServiceEventInfo info
{name}_Request[<=1] request
{name}_Response[<=1] response
"""


def interface_share_dir() -> Path:
    """The installed `share/prefmpc_msgs` folder holding the .msg and .srv files."""
    if os.environ.get("AMENT_PREFIX_PATH"):
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE))
    import prefmpc_msgs

    # <prefix>/lib/python3.X/site-packages/prefmpc_msgs/__init__.py -> <prefix>/share/prefmpc_msgs
    return Path(prefmpc_msgs.__file__).resolve().parents[4] / "share" / PACKAGE


def interface_definitions() -> dict[str, str]:
    """Type name (`prefmpc_msgs/msg/X`, `prefmpc_msgs/srv/Y_Request`, ...) -> .msg text."""
    share = interface_share_dir()
    definitions = {
        f"{PACKAGE}/msg/{path.stem}": path.read_text() for path in sorted(share.glob("msg/*.msg"))
    }
    for path in sorted(share.glob("srv/*.srv")):
        request, response = path.read_text().split("\n---\n")
        name = f"{PACKAGE}/srv/{path.stem}"
        definitions[f"{name}_Request"] = request
        definitions[f"{name}_Response"] = response
        definitions[f"{name}_Event"] = _EVENT_TEMPLATE.format(name=path.stem)
    if not definitions:
        raise FileNotFoundError(f"no .msg or .srv files of {PACKAGE} under {share}")
    return definitions


def rosbags_type(ros_type: str) -> str:
    """rosbags' name of a ROS type: service types live under `pkg/srv/msg/Name` there."""
    return normalize_msgtype(ros_type)


@cache
def prefmpc_typestore() -> Typestore:
    """ROS 2 Jazzy's types plus all prefmpc_msgs types (shared; do not register more into it)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in interface_definitions().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store
