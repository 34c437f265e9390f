"""prefmpc_common: what every prefmpc package stands on.

`names` (topic and service names; plain strings, no rclpy) and `config` (configuration
dataclasses as parameters and flags) import nothing of ROS; `qos`, `node`, `spin`, `messages`,
`interfaces` are the rclpy side; `durable_log` the append-only, fsynced JSON-lines log.
Import the submodules directly.
"""
