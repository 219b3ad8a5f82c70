#!/usr/bin/env bash
# Install the Debian packages the project needs when they are missing (idempotent).
#   libegl1 libgl1-mesa-dri : MuJoCo offscreen rendering on the CPU (EGL + Mesa llvmpipe)
#   sweethome3d-furniture   : the CC0 / CC-BY furniture models of the simulated room
#   cmake g++ ninja-build   : scripts/build_interfaces.sh (tf2_msgs, vision_msgs from .msg files)
set -euo pipefail
PKGS=(libegl1 libgl1-mesa-dri libgles2 sweethome3d-furniture cmake g++ ninja-build)
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
echo "setup: installing Debian packages: ${missing[*]}"
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    SUDO=sudo
  else
    echo "setup: error: missing Debian packages ${missing[*]} and not root." >&2
    echo "setup: run:  sudo apt-get install -y ${missing[*]}" >&2
    exit 1
  fi
else
  SUDO=
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get install -y --no-install-recommends "${missing[@]}" >/dev/null 2>&1 || {
  $SUDO apt-get update >/dev/null
  $SUDO apt-get install -y --no-install-recommends "${missing[@]}"
}
