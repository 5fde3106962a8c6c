#!/usr/bin/env bash
# Checks the Debian system libraries that open3d needs (and python3-venv for `make setup`).
# As root, installs the missing ones with apt-get; otherwise prints the exact command and fails.
set -euo pipefail
needed=(libgl1 libegl1 libusb-1.0-0)
missing=()
if ! command -v dpkg-query >/dev/null 2>&1; then
  echo "check_system_libs: not a Debian-like system (no dpkg-query); make sure these are installed: ${needed[*]}"
  exit 0
fi
for pkg in "${needed[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$pkg")
  fi
done
if ! python3 -c "import venv, ensurepip" >/dev/null 2>&1; then
  missing+=("python3-venv")
fi
if [ ${#missing[@]} -eq 0 ]; then
  exit 0
fi
cmd="apt-get update && apt-get install -y --no-install-recommends ${missing[*]}"
if [ "$(id -u)" -eq 0 ]; then
  echo "check_system_libs: installing missing system packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q
  apt-get install -y -q --no-install-recommends "${missing[@]}"
else
  echo "check_system_libs: missing system packages: ${missing[*]}" >&2
  echo "Install them with:  sudo sh -c '$cmd'" >&2
  exit 1
fi
