#!/usr/bin/env bash
# Build the standard interface packages the PyPI ROS wheels lack (scripts/interfaces/: tf2_msgs,
# vision_msgs) into the venv, an ament prefix, with the rosidl generator wheels. Idempotent: a
# package that already imports (a real ROS install, or an earlier build) is left alone.
#   usage: scripts/build_interfaces.sh VENV
set -euo pipefail
VENV=$(cd "${1:?usage: build_interfaces.sh VENV}" && pwd)
HERE=$(cd "$(dirname "$0")/interfaces" && pwd)
PY="$VENV/bin/python"
BUILD="$VENV/build/interfaces"
export PATH="$VENV/bin:$PATH" AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
for pkg in tf2_msgs vision_msgs; do
  if "$PY" -c "import $pkg.msg" >/dev/null 2>&1; then
    continue
  fi
  echo "setup: building $pkg from scripts/interfaces/$pkg (rosidl)"
  rm -rf "$BUILD/$pkg" && mkdir -p "$BUILD/$pkg"
  log="$BUILD/$pkg.log"
  if ! { cmake -S "$HERE/$pkg" -B "$BUILD/$pkg" -G Ninja -DCMAKE_BUILD_TYPE=Release \
           -DCMAKE_PREFIX_PATH="$VENV" -DCMAKE_INSTALL_PREFIX="$VENV" \
           -DPython3_EXECUTABLE="$PY" -DBUILD_TESTING=OFF \
         && cmake --build "$BUILD/$pkg" && cmake --install "$BUILD/$pkg"; } >"$log" 2>&1; then
    tail -30 "$log" >&2
    echo "setup: error: building $pkg failed (full log: $log)" >&2
    exit 1
  fi
  "$PY" -c "import $pkg.msg" || { echo "setup: error: $pkg built but does not import" >&2; exit 1; }
done
