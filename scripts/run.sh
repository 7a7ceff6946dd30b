#!/usr/bin/env bash
# The main job: set up (idempotent), then the whole node graph (sim_node and primitives_node in one
# arm_container process, camera_node, policy_node, recorder_node, over localhost DDS, on sim time) unfolds a seeded cloth
# for 10 interactions with the shipped policy (models/qdp_policy.pt), recording a rosbag2 bag (MCAP); coverage
# per step is printed as the policy logs it, and the report (coverage plot, before/after images with the pick
# and place) is written from the bag at the end.
#   bash scripts/run.sh [--seed N] [--interactions N] [--out DIR] [--checkpoint PATH] [--sim-param KEY:=VALUE ...]
#                       [--policy-param KEY:=VALUE ...] [--controller internal|external] [--coverage sim|camera]
# --sim-param overrides one of sim_node's parameters after config/bringup.yaml (repeatable), e.g. the shipped
# policy's 8 x 8 training cloth: --sim-param physics.grid_per_edge:=8 --sim-param gripper.grasp_radius_m:=0.07
# --policy-param overrides one of policy_node's (config/policy.yaml), e.g. every move made: stop_on_value:=false
# --controller external: primitives_node streams pose targets to the robot's Cartesian controller (in the sim its
# stand-in runs next to sim_node in arm_container) instead of running the 1 kHz law itself (internal, the default)
# --coverage camera: the statuses' coverage is the camera's (coverage_node), as on a real cell; sim (the default):
# the sim's ground truth
# The episode ends at the target coverage, when no move is expected to help (the policy's own value), or after
# the interactions; policy_node and the report say which.
# Bad arguments (a --checkpoint that does not exist, --interactions 0, an --out that cannot be written, an unknown
# --sim-param key) end the script before anything starts, with one line and exit code 2 (qdp_bringup checks them).
# The scripted fast-gripper demo of the simulator alone stays available: .venv/bin/qdp_sim_demo --help
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"

fail() { echo "run.sh: error: $*" >&2; exit 2; }

seed=0
interactions=10
out=outputs/run
checkpoint=""
sim_params=()
policy_params=()
controller_args=()
coverage_args=()
while (($#)); do
  case "$1" in
    --seed|--interactions|--out|--checkpoint|--sim-param|--policy-param|--controller|--coverage)
      (($# >= 2)) || fail "$1: a value is missing (see the usage at the top of scripts/run.sh)" ;;&
    --seed) seed="$2"; shift 2 ;;
    --interactions) interactions="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --checkpoint) checkpoint="$2"; shift 2 ;;
    --sim-param) sim_params+=(--sim-param "$2"); shift 2 ;;
    --policy-param) policy_params+=(--policy-param "$2"); shift 2 ;;
    --controller) controller_args=(--controller "$2"); shift 2 ;;
    --coverage) coverage_args=(--coverage "$2"); shift 2 ;;
    *) fail "$1 is not allowed; expected one of --seed, --interactions, --out, --checkpoint, --sim-param," \
         "--policy-param, --controller, --coverage" ;;
  esac
done
# --out: a directory that can be made and written (tried with a file: root ignores permissions), made by nobody yet
[[ -n "$out" ]] || fail "--out: '' is not allowed; expected a directory path"
probe_dir="$out"
while [[ ! -e "$probe_dir" ]]; do probe_dir="$(dirname "$probe_dir")"; done
[[ -d "$probe_dir" ]] || fail "--out: $out is not allowed ($probe_dir is a file); expected a directory that can be created and written"
probe="$(mktemp -p "$probe_dir" .qdp_write_check.XXXXXX 2>/dev/null)" \
  || fail "--out: $out is not allowed (cannot create files in $probe_dir); expected a directory that can be created and written"
rm -f "$probe"
# A checkpoint the user names must exist (qdp_bringup checks it); the untrained fallback is only for a clone
# without the shipped model when none was named.
untrained=0
if [[ -z "$checkpoint" ]]; then
  checkpoint=models/qdp_policy.pt
  [[ -f "$checkpoint" ]] || untrained=1
fi
bag="$out/bag_seed${seed}_$(date +%Y%m%d_%H%M%S)"
if ((untrained)); then
  # made outside --out, so that a refused argument leaves --out as it was; moved there once all is checked
  staging="$(mktemp -d)"
  trap 'rm -rf "$staging"' EXIT
  checkpoint="$staging/untrained_policy.pt"
  .venv/bin/python -c "import sys; from qdp_policy.core.inference import write_untrained_checkpoint as w; w(sys.argv[1])" "$checkpoint"
  policy_params+=(--policy-param stop_on_value:=false)  # an untrained network's value means nothing
fi
bringup_args=(--seed "$seed" --interactions "$interactions" --bag "$bag" --timeout-s 3600 "${sim_params[@]}"
              "${controller_args[@]}" "${coverage_args[@]}")
# Every argument checked before anything starts or is written: qdp_bringup's own one-line error and exit code.
QDP_CHECK_ONLY=1 .venv/bin/qdp_bringup "${bringup_args[@]}" --checkpoint "$checkpoint" "${policy_params[@]}" \
  >/dev/null || exit $?
mkdir -p "$out"
if ((untrained)); then
  mv "$checkpoint" "$out/untrained_policy.pt"
  checkpoint="$out/untrained_policy.pt"
  echo "[run] WARNING: models/qdp_policy.pt not found: using an UNTRAINED policy ($checkpoint); train one with qdp_train"
fi
start=$(date +%s)
rc=0
.venv/bin/qdp_bringup "${bringup_args[@]}" --checkpoint "$checkpoint" "${policy_params[@]}" || rc=$?
echo "[run] graph stopped after $(( $(date +%s) - start )) s (exit code $rc); bag: $bag"
if [[ ! -d "$bag" ]]; then
  echo "[run] no bag was recorded: no report" >&2
  exit $((rc ? rc : 1))
fi
report_rc=0
.venv/bin/qdp_bag_report "$bag" --out "$out/report.png" || report_rc=$?
exit $((rc ? rc : report_rc))
