#!/usr/bin/env bash
# The main job: set up (idempotent, fast when nothing changed), then one simulated unfolding episode:
# a seeded cloth is crumpled, scripted grasp-and-move actions follow, coverage is printed per step and
# before/after images are written to outputs/demo/. Extra arguments go to the demo (--seed, --steps, --out).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
bash scripts/setup.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$ROOT/config/fastdds_localhost.xml}"
exec .venv/bin/python -m qdp_franka_sim.demo "$@"
