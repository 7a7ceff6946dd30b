#!/usr/bin/env bash
# The main job: set up (idempotent, fast when nothing changed), then one simulated unfolding episode:
# a seeded cloth is crumpled, scripted grasp-and-move actions follow, coverage is printed per step and
# before/after images are written to outputs/demo/. Extra arguments go to the demo (--seed, --steps, --out).
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
exec .venv/bin/python -m qdp_franka_sim.demo "$@"
