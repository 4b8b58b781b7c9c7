#!/usr/bin/env bash
# Installs the Debian 12 packages thorgrasp builds and runs with (run as root, or with sudo).
set -euo pipefail
if [ "$(id -u)" -ne 0 ]; then exec sudo "$0" "$@"; fi
packages=(
  build-essential cmake pkg-config git
  libbullet-dev libbullet-extras-dev libeigen3-dev libopencv-dev libpcl-dev
  libegl-dev libegl-mesa0 libgl1-mesa-dri libgl-dev libgles-dev
  libassimp-dev libqhull-dev liburdfdom-dev nlohmann-json3-dev libcli11-dev
  libavcodec-dev libavformat-dev libswscale-dev libavutil-dev
  libgtest-dev libgmock-dev libbenchmark-dev ffmpeg libglfw3-dev
  xvfb xdotool slurm-wlm munge
)
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${packages[@]}"
