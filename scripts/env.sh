# Source me: `source scripts/env.sh` gives a shell where the fourwia packages import and their
# executables run: the venv (pip ROS 2 Jazzy) or the system ROS 2 Jazzy, plus the workspace overlay.
# Works from bash and zsh; safe to source twice.
_fw_root="$(cd "$(dirname "${BASH_SOURCE[0]:-${(%):-%x}}")/.." && pwd)"
_fw_venv="$_fw_root/.venv"
# The ROS and colcon setup scripts read unset variables: source them with nounset off, then
# restore the caller's setting (scripts/test.sh and run.sh use `set -u`).
case $- in *u*) _fw_nounset=1; set +u;; *) _fw_nounset=;; esac

if [ -z "${FOURWIA_USE_PIP_ROS:-}" ] && [ -f /opt/ros/jazzy/setup.bash ]; then
    # shellcheck disable=SC1091
    . /opt/ros/jazzy/setup.bash
fi
if [ -f "$_fw_venv/bin/activate" ]; then
    # shellcheck disable=SC1091
    VIRTUAL_ENV_DISABLE_PROMPT=1 . "$_fw_venv/bin/activate"
    # pip ROS: the wheels keep their ament index and CMake configs under the venv prefix.
    if [ ! -f /opt/ros/jazzy/setup.bash ] || [ -n "${FOURWIA_USE_PIP_ROS:-}" ]; then
        case ":${AMENT_PREFIX_PATH:-}:" in *":$_fw_venv:"*) ;; *)
            export AMENT_PREFIX_PATH="$_fw_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}";; esac
        case ":${CMAKE_PREFIX_PATH:-}:" in *":$_fw_venv:"*) ;; *)
            export CMAKE_PREFIX_PATH="$_fw_venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}";; esac
        # What ros_wheels_bootstrapper would otherwise do by re-executing every Python start:
        # put the wheels' shared libraries on LD_LIBRARY_PATH once, here.
        for _fw_lib in "$_fw_venv/lib" "$_fw_venv"/lib/python3.11/site-packages/ros_*.libs; do
            [ -d "$_fw_lib" ] || continue
            case ":${LD_LIBRARY_PATH:-}:" in *":$_fw_lib:"*) ;; *)
                export LD_LIBRARY_PATH="$_fw_lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}";; esac
        done
        unset _fw_lib
        export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
    fi
fi
if [ -z "${FOURWIA_ENV_NO_OVERLAY:-}" ] && [ -f "$_fw_root/install/local_setup.bash" ]; then
    # shellcheck disable=SC1091
    . "$_fw_root/install/local_setup.bash"
fi
# Keep this workspace's graph on loopback unless the caller chose otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export PYTHONUNBUFFERED=1
[ -n "$_fw_nounset" ] && set -u
unset _fw_root _fw_venv _fw_nounset
