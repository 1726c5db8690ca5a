# Source from the workspace root: the venv, the built workspace, and loopback-only DDS.
# ROS_AUTOMATIC_DISCOVERY_RANGE stays as the user set it; unset it means LOCALHOST here.
_ws="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$_ws/.venv/bin/activate"
export AMENT_PREFIX_PATH="$_ws/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
source "$_ws/install/setup.bash"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# `underact topic echo ...`: the introspection command (package underact_cli) on the PATH
export PATH="$_ws/install/underact_cli/lib/underact_cli${PATH:+:$PATH}"
unset _ws
