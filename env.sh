# The environment of a ROS 2 Jazzy user for this repository; source it from bash or zsh:
#   source env.sh
# - the Python environment: the active virtualenv, else this repository's .venv (made by `make setup`);
# - the colcon install of fsp_ros (install/setup.bash, made by `make build`), if built;
# - AMENT_PREFIX_PATH with the virtualenv's prefix: the ROS wheels install their ament index and
#   message definitions in <venv>/share, which `ros2 interface show`, `ros2 bag` and the nodes'
#   package look-ups only find through this path;
# - ROS_DISTRO=jazzy, ROS_VERSION=2, ROS_PYTHON_VERSION=3, as a Jazzy setup script sets them.
if [ -n "${BASH_SOURCE[0]:-}" ]; then
    _fsp_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
else
    _fsp_repo="$(cd "$(dirname "$0")" && pwd)"  # zsh sets $0 to the sourced file
fi
_fsp_venv="${VIRTUAL_ENV:-$_fsp_repo/.venv}"
if [ ! -x "$_fsp_venv/bin/python" ]; then
    echo "env.sh: no Python environment at $_fsp_venv: run 'make setup' first" >&2
else
    [ "${VIRTUAL_ENV:-}" = "$_fsp_venv" ] || . "$_fsp_venv/bin/activate"
    if [ -f "$_fsp_repo/install/setup.bash" ] && [ -n "${BASH_VERSION:-}" ]; then
        . "$_fsp_repo/install/setup.bash"
    elif [ -f "$_fsp_repo/install/setup.zsh" ] && [ -n "${ZSH_VERSION:-}" ]; then
        . "$_fsp_repo/install/setup.zsh"
    fi
    case ":${AMENT_PREFIX_PATH:-}:" in
        *":$_fsp_venv:"*) ;;
        *) export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$_fsp_venv" ;;
    esac
    export ROS_DISTRO=jazzy ROS_VERSION=2 ROS_PYTHON_VERSION=3
fi
unset _fsp_repo _fsp_venv
