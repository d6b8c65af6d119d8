#!/usr/bin/env bash
# Set up .venv (Python 3.11) with every dependency, build the interface package
# into the venv prefix, and install thermal_piml_ros (non-editable, so the
# share/ data files and the ament index marker are installed too).
# Idempotent: a second run only re-installs the package itself.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
PY=${PYTHON:-python3.11}
VENV=$ROOT/.venv
if [ ! -x "$VENV/bin/python" ]; then
  echo "[setup] creating $VENV with $PY"
  "$PY" -m venv "$VENV"
fi
VPY=$VENV/bin/python
stamp=$VENV/.requirements.sha
want=$(sha256sum requirements.txt | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[setup] installing requirements (a few minutes on a fresh machine)"
  "$VPY" -m pip install -q --disable-pip-version-check -r requirements.txt
  echo "$want" > "$stamp"
  rm -f "$VENV/.interfaces.sha"
fi
# Interface package (rosidl, ament_cmake) -> installed into the venv prefix.
istamp=$VENV/.interfaces.sha
iwant=$(cat interfaces/thermal_piml_interfaces/CMakeLists.txt interfaces/thermal_piml_interfaces/package.xml \
        interfaces/thermal_piml_interfaces/msg/*.msg interfaces/thermal_piml_interfaces/srv/*.srv | sha256sum | cut -d' ' -f1)
if [ ! -f "$istamp" ] || [ "$(cat "$istamp")" != "$iwant" ]; then
  echo "[setup] building thermal_piml_interfaces into the venv"
  "$VPY" scripts/fix_ros_cmake_paths.py
  BUILD=$ROOT/build/thermal_piml_interfaces
  rm -rf "$BUILD"; mkdir -p "$BUILD"
  export AMENT_PREFIX_PATH=$VENV CMAKE_PREFIX_PATH=$VENV PATH=$VENV/bin:$PATH
  "$VENV/bin/cmake" -S interfaces/thermal_piml_interfaces -B "$BUILD" -G Ninja \
    -DCMAKE_INSTALL_PREFIX="$VENV" -DPython3_EXECUTABLE="$VPY" -DBUILD_TESTING=OFF \
    -DCMAKE_BUILD_TYPE=Release > "$BUILD.log" 2>&1 || { tail -30 "$BUILD.log"; exit 1; }
  "$VENV/bin/cmake" --build "$BUILD" --target install >> "$BUILD.log" 2>&1 || { tail -30 "$BUILD.log"; exit 1; }
  echo "$iwant" > "$istamp"
fi
echo "[setup] installing thermal_piml_ros"
"$VPY" -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation --force-reinstall . > /dev/null
echo "[setup] done: $VENV"
