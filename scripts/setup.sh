#!/usr/bin/env bash
# Idempotent setup of qdp: .venv (python3.11), pinned requirements, the Export.cmake path fix of the ROS
# wheels, and a colcon build of ros2_ws/src straight into .venv (nothing to source afterwards).
# Each step is skipped when its stamp matches, so a no-op run takes well under a second.
# Environment: QDP_FORCE_BUILD=1 rebuilds even if the stamp matches; MAKEFLAGS is passed to CMake builds.
set -euo pipefail
if (($#)); then
  echo "setup.sh: error: $1: setup.sh takes no arguments (QDP_FORCE_BUILD=1 in the environment rebuilds)" >&2
  exit 2
fi

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="$ROOT/.venv"
PY="$VENV/bin/python"
REQ_STAMP="$VENV/.qdp-req-hash"
BUILD_STAMP="$VENV/.qdp-build-hash"
WS="$ROOT/ros2_ws"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

did_something=0
log() { did_something=1; echo "[setup] $*"; }
die() { echo "[setup] ERROR: $*" >&2; exit 1; }
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f s", b - a }'; }

# 1. The virtual environment.
if [[ ! -x "$PY" ]]; then
  command -v python3.11 >/dev/null || die "python3.11 not found on PATH; install Python 3.11 first"
  log "creating .venv with $(command -v python3.11)"
  python3.11 -m venv "$VENV"
  # A new venv means nothing is installed or built in it yet.
  rm -f "$REQ_STAMP" "$BUILD_STAMP"
fi

# 2. Pinned requirements.
req_hash="$(sha256sum requirements.txt | cut -d' ' -f1)"
if [[ "$(cat "$REQ_STAMP" 2>/dev/null || true)" != "$req_hash" ]]; then
  t0="$(now)"
  log "installing requirements.txt (a few minutes on a fresh venv)"
  # This machine's pip.conf names find-links folders that do not exist: drop pip's warning per package.
  "$PY" -m pip install --quiet --disable-pip-version-check -r requirements.txt \
    2> >(grep -v "^WARNING: Location 'file://.*' is ignored: it is neither a file nor a directory" >&2)
  echo "$req_hash" >"$REQ_STAMP"
  rm -f "$BUILD_STAMP"  # new wheels: rebuild the workspace against them
  log "requirements installed in $(since "$t0")"
fi

# 3. The ROS wheels' CMake exports carry the wheel build machine's Python and numpy include dirs.
WHEEL_PY_INC="/opt/python/cp311-cp311/include/python3.11"
WHEEL_NP_INC="/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"
mapfile -t stale < <(grep -l -F -e "$WHEEL_PY_INC" -e "$WHEEL_NP_INC" "$VENV"/share/*/cmake/*Export.cmake 2>/dev/null || true)
if ((${#stale[@]})); then
  py_inc="$("$PY" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
  np_inc="$("$PY" -c 'import numpy; print(numpy.get_include())')"
  [[ -f "$py_inc/Python.h" ]] || die "Python headers missing in $py_inc (Debian's python3 needs python3-dev)"
  log "patching include paths in ${#stale[@]} Export.cmake files"
  sed -i -e "s|$WHEEL_PY_INC|$py_inc|g" -e "s|$WHEEL_NP_INC|$np_inc|g" "${stale[@]}"
fi

# 4. colcon build into the venv, when package metadata or interface definitions changed.
# Python sources are not hashed: --symlink-install makes edits to src/**/*.py live without a rebuild.
mapfile -t pkg_dirs < <(find src -mindepth 2 -maxdepth 2 -name package.xml -printf '%h\n' | LC_ALL=C sort)
((${#pkg_dirs[@]})) || die "no packages (src/*/package.xml) found"
# src/franka_msgs is qdp's copy of franka_ros2's gripper interfaces: where a franka_msgs is installed already (a
# sourced ROS 2 with franka_ros2 puts it on AMENT_PREFIX_PATH), that one is used and the copy is not built.
external_franka=""
IFS=: read -r -a ament_prefixes <<<"${AMENT_PREFIX_PATH:-}"
for prefix in "${ament_prefixes[@]}"; do
  [[ -n "$prefix" && "$(realpath -m "$prefix")" != "$(realpath -m "$VENV")" ]] || continue
  if [[ -e "$prefix/share/ament_index/resource_index/packages/franka_msgs" ]]; then external_franka="$prefix"; break; fi
done
skip_args=()
if [[ -n "$external_franka" ]]; then
  mapfile -t pkg_dirs < <(printf '%s\n' "${pkg_dirs[@]}" | grep -v -x 'src/franka_msgs')
  skip_args=(--packages-skip franka_msgs)
fi
build_hash="$(
  find src \( -name __pycache__ -o -name '*.egg-info' \) -prune -o -type f \
    \( -name package.xml -o -name setup.py -o -name setup.cfg -o -name CMakeLists.txt \
       -o -name '*.msg' -o -name '*.srv' -o -name '*.action' \) -print0 \
    | LC_ALL=C sort -z | xargs -0 sha256sum
  # qdp_common installs config/* into share/ (as symlinks): a new file there needs a build, an edit not.
  find config -maxdepth 1 -type f \( -name '*.xml' -o -name '*.yaml' \) | LC_ALL=C sort
  echo "franka_msgs from: ${external_franka:-src/franka_msgs}"
)"
build_hash="$(sha256sum <<<"$build_hash" | cut -d' ' -f1)"
need_build=0
[[ "${QDP_FORCE_BUILD:-0}" == 1 ]] && need_build=1
[[ "$(cat "$BUILD_STAMP" 2>/dev/null || true)" != "$build_hash" ]] && need_build=1
# The symlink install points into ros2_ws/build: rebuild if that (or a package's install) went missing.
for dir in "${pkg_dirs[@]}"; do
  pkg="${dir#src/}"
  [[ -e "$VENV/share/ament_index/resource_index/packages/$pkg" && -d "$WS/build/$pkg" ]] || need_build=1
done
if ((need_build)); then
  t0="$(now)"
  [[ -z "$external_franka" ]] || log "franka_msgs is installed in $external_franka: src/franka_msgs is not built"
  log "colcon build of ${#pkg_dirs[@]} packages into .venv (log: ros2_ws/log/latest_build)"
  mkdir -p "$WS/log"
  if ! (
    export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH"
    "$VENV/bin/colcon" --log-base "$WS/log" build \
      --merge-install --symlink-install --install-base "$VENV" \
      --base-paths "$WS/src" --build-base "$WS/build" "${skip_args[@]}" \
      --parallel-workers 1 --event-handlers console_direct- console_start_end- console_stderr- status- \
      --cmake-args -DBUILD_TESTING=OFF "-DPython3_EXECUTABLE=$PY" \
      >"$WS/log/setup-colcon.out" 2>&1
  ); then
    tail -n 40 "$WS/log/setup-colcon.out" >&2
    die "colcon build failed; full output in ros2_ws/log/setup-colcon.out and ros2_ws/log/latest_build"
  fi
  echo "$build_hash" >"$BUILD_STAMP"
  log "built in $(since "$t0")"
fi

# 5. colcon's symlink install of ament_python packages (setup.py develop) only becomes importable by
# sourcing a PYTHONPATH hook (share/<pkg>/hook/pythonpath_develop.dsv). Nothing is sourced here, so the
# same entries go into a .pth file: ros2_ws/build/<pkg> holds a symlink to src/<pkg>/<pkg> (edits and
# new modules are live) and the egg-info that the console scripts look their entry points up in.
site_packages="$(echo "$VENV"/lib/python3.*/site-packages)"
pth_file="$site_packages/qdp_develop.pth"
pth_text="# written by scripts/setup.sh: colcon --symlink-install builds of the qdp ament_python packages"
for dir in "${pkg_dirs[@]}"; do
  if [[ -f "$dir/setup.py" ]]; then pth_text+=$'\n'"$WS/build/${dir#src/}"; fi
done
if [[ "$(cat "$pth_file" 2>/dev/null || true)" != "$pth_text" ]]; then
  log "writing $(basename "$pth_file") (ament_python packages importable without sourcing)"
  printf '%s\n' "$pth_text" >"$pth_file"
fi

# 6. No `ros2 run` here: put each package's executables (<venv>/lib/<pkg>/<exe>) on the venv's PATH too.
for exe in "$VENV"/lib/qdp_*/*; do
  [[ -f "$exe" && -x "$exe" ]] || continue
  link="$VENV/bin/$(basename "$exe")"
  target="../lib/$(basename "$(dirname "$exe")")/$(basename "$exe")"
  [[ "$(readlink "$link" 2>/dev/null || true)" == "$target" ]] || ln -sfn "$target" "$link"
done
for link in "$VENV"/bin/*; do
  if [[ -L "$link" && "$(readlink "$link")" == ../lib/qdp_* && ! -e "$link" ]]; then rm -f "$link"; fi
done
((did_something)) || echo "[setup] up to date"
