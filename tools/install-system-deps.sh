#!/usr/bin/env bash
# The system packages mivs needs on Debian/Ubuntu, for the README's set-up and for .ci/run:
# a C++17 compiler, Python's venv, and EGL + Mesa for headless MuJoCo rendering.
# --ci adds GoogleTest and Eigen, for the C++ unit tests built under the sanitizers, and clang,
# for the build with the other compiler.
# Run as root (or through sudo).
set -euo pipefail
packages=(g++ python3-venv python3-dev
          libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libgles2 libglx-mesa0 libopengl0)
case "${1:-}" in
  --ci) packages+=(libgtest-dev libeigen3-dev clang) ;;
  "") ;;
  *) echo "usage: $0 [--ci]" >&2; exit 2 ;;
esac
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq --no-install-recommends "${packages[@]}" >/dev/null
