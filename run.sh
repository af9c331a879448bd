#!/usr/bin/env bash
# Quick start: installs what is missing (Debian 12, apt-get), builds, and runs Pleno's main job:
# the viewer training the built-in scene, or its headless equivalent when there is no display.
# Extra arguments go to pleno, e.g. ./run.sh train builtin:default --seconds 30
set -euo pipefail
cd "$(dirname "$0")"
./third_party/install_deps.sh
BUILD_DIR=${PLENO_BUILD_DIR:-build}
cmake -S . -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD_DIR" --target pleno -j"$(nproc)"
exec "./$BUILD_DIR/pleno" "$@"
