#!/usr/bin/env bash
# Optional system packages: tmux, and for offscreen rendering of the simulation (sim_bridge.sim.render,
# the lfd_sim sim/render service): OSMesa, a software OpenGL that needs no display or GPU.
# Without it rendering falls back to EGL if present, else its tests skip with the reason.
# Needs root (apt); harmless to run twice.
set -euo pipefail
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
# tmux: the keyboard teleop's test drives lfd_teleop_keyboard in it (skipped without)
if ! command -v tmux >/dev/null && command -v apt-get >/dev/null; then
    $SUDO apt-get update -qq && $SUDO env DEBIAN_FRONTEND=noninteractive \
        apt-get install -y -qq tmux || echo "tmux not installed (its test skips)" >&2
fi
if ldconfig -p 2>/dev/null | grep -q libOSMesa.so; then
    echo "libOSMesa present"
    exit 0
fi
if ! command -v apt-get >/dev/null; then
    echo "no apt-get: install an OSMesa (or EGL) OpenGL by hand for rendering" >&2
    exit 1
fi
$SUDO apt-get update -qq
$SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libosmesa6
echo "installed libosmesa6 (use MUJOCO_GL=osmesa; sim_bridge.sim.render picks it by default)"
