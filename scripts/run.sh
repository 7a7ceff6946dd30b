#!/usr/bin/env bash
# The main job: set up (idempotent), then the whole node graph (sim_node and primitives_node in one
# arm_container process, camera_node, policy_node, recorder_node, over localhost DDS, on sim time) unfolds a seeded cloth
# for 10 interactions with the shipped policy (models/qdp_policy.pt), recording a rosbag2 bag (MCAP); coverage
# per step is printed as the policy logs it, and the report (coverage plot, before/after images with the pick
# and place) is written from the bag at the end.
#   bash scripts/run.sh [--seed N] [--interactions N] [--out DIR] [--checkpoint PATH] [--sim-param KEY:=VALUE ...]
#                       [--policy-param KEY:=VALUE ...]
# --sim-param overrides one of sim_node's parameters after config/bringup.yaml (repeatable), e.g. the shipped
# policy's 8 x 8 training cloth: --sim-param physics.grid_per_edge:=8 --sim-param gripper.grasp_radius_m:=0.07
# --policy-param overrides one of policy_node's (config/policy.yaml), e.g. every move made: stop_on_value:=false
# The episode ends at the target coverage, when no move is expected to help (the policy's own value), or after
# the interactions; policy_node and the report say which.
# The scripted fast-gripper demo of the simulator alone stays available: .venv/bin/qdp_sim_demo --help
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"

seed=0
interactions=10
out=outputs/run
checkpoint=models/qdp_policy.pt
sim_params=()
policy_params=()
while (($#)); do
  case "$1" in
    --seed) seed="$2"; shift 2 ;;
    --interactions) interactions="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --checkpoint) checkpoint="$2"; shift 2 ;;
    --sim-param) sim_params+=(--sim-param "$2"); shift 2 ;;
    --policy-param) policy_params+=(--policy-param "$2"); shift 2 ;;
    *) echo "[run] unknown argument $1 (use --seed, --interactions, --out, --checkpoint, --sim-param," \
         "--policy-param)" >&2; exit 2 ;;
  esac
done
mkdir -p "$out"
if [[ ! -f "$checkpoint" ]]; then
  checkpoint="$out/untrained_policy.pt"
  echo "[run] WARNING: models/qdp_policy.pt not found: using an UNTRAINED policy ($checkpoint); train one with qdp_train"
  .venv/bin/python -c "import sys; from qdp_policy.core.inference import write_untrained_checkpoint as w; w(sys.argv[1])" "$checkpoint"
  policy_params+=(--policy-param stop_on_value:=false)  # an untrained network's value means nothing
fi
bag="$out/bag_seed${seed}_$(date +%Y%m%d_%H%M%S)"
start=$(date +%s)
rc=0
.venv/bin/qdp_bringup --seed "$seed" --interactions "$interactions" --checkpoint "$checkpoint" --bag "$bag" \
  --timeout-s 3600 "${sim_params[@]}" "${policy_params[@]}" || rc=$?
echo "[run] graph stopped after $(( $(date +%s) - start )) s (exit code $rc); bag: $bag"
.venv/bin/qdp_bag_report "$bag" --out "$out/report.png"
exit "$rc"
