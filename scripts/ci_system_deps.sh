#!/usr/bin/env bash
# Optional system packages: tmux, an X server for the view, and for offscreen rendering of the simulation (sim_bridge.sim.render,
# the lfd_sim sim/render service): OSMesa, a software OpenGL that needs no display or GPU.
# Without it rendering falls back to EGL if present, else its tests skip with the reason.
# Needs root (apt); harmless to run twice.
set -euo pipefail
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
# tmux (the keyboard teleop's test drives lfd_teleop_keyboard in it); Xvfb, Mesa, xwd,
# ImageMagick and xdotool (lfd_view's window tests: a screenshot, a scripted mouse drag).
# Each test skips without its tools.
need=()
command -v tmux >/dev/null || need+=(tmux)
command -v Xvfb >/dev/null || need+=(xvfb libgl1-mesa-dri)
command -v xwd >/dev/null || need+=(x11-apps)
command -v convert >/dev/null || need+=(imagemagick)
command -v xdotool >/dev/null || need+=(xdotool)
if [ ${#need[@]} -gt 0 ] && command -v apt-get >/dev/null; then
    { $SUDO apt-get update -qq && $SUDO env DEBIAN_FRONTEND=noninteractive \
        apt-get install -y -qq "${need[@]}"; } || echo "not installed: ${need[*]} (their tests skip)" >&2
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
