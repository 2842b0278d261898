# The environment of a checkout that tools/setup.sh has built, for the calling
# shell: ". tools/env.sh" (bash).  Puts .venv/bin on PATH, sources the colcon
# install tree and sets HASEL_ROS_BIN, where 'ros2 run hasel_ros <name>' would
# look.  Meant to be sourced: it never exits, changes directory or sets shell
# options, and returns 1 if there is nothing built yet.
hasel_ros_repo=$(CDPATH='' cd -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd)
if [ ! -f "$hasel_ros_repo/install/setup.bash" ]; then
  echo "env: no install tree in $hasel_ros_repo; run tools/setup.sh first" >&2
  unset hasel_ros_repo
  return 1
fi
# The ROS 2 Jazzy wheels live in the virtual environment.
export AMENT_PREFIX_PATH="$hasel_ros_repo/.venv"
# shellcheck disable=SC1091
source "$hasel_ros_repo/install/setup.bash"
export PATH="$hasel_ros_repo/.venv/bin:$PATH"
export HASEL_ROS_BIN="$hasel_ros_repo/install/hasel_ros/lib/hasel_ros"
unset hasel_ros_repo
