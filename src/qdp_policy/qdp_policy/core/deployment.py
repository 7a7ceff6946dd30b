"""What policy_node loads at its start, ROS-free: the policy from its checkpoint, checked against the primitives' rules
and the stop rule. Each problem is one cli.UsageError naming the parameter, its value and what is allowed
(qdp_common.cli's bad-input contract)."""

from __future__ import annotations

from qdp_common import cli
from qdp_policy.core.deploy import PolicyNodeConfig
from qdp_policy.core.stop import StopRule, checkpoint_value_stop_problem


def load_runner(cfg: PolicyNodeConfig):  # -> PolicyRunner
    """The checkpoint `cfg` names as a PolicyRunner, its goals checked by config/primitives.yaml's rules; refused
    when it is missing or unreadable, or when the value rule is on and the checkpoint cannot be read by it."""
    # deferred: torch and pinocchio load with the checkpoint, after the node's parameters are checked
    from qdp_policy.core.inference import CheckpointError, PolicyRunner
    from qdp_primitives.core.load import load_primitives_config

    path = cfg.checkpoint_path()
    allowed = "a policy checkpoint qdp_train wrote"
    if not path.is_file():
        raise cli.UsageError("checkpoint", str(path), allowed,
                             "it does not exist: train one (`qdp_train --run-dir runs/NAME`, then copy "
                             "runs/NAME/checkpoint.pt there) or pass `-p checkpoint:=PATH`")
    with cli.refused_as("checkpoint", str(path), allowed, (CheckpointError,)):
        runner = PolicyRunner.from_checkpoint(path, cfg.device or None, min_move_m=cfg.min_move_m,
                                              place_margin_m=cfg.place_margin_m)
    runner.check_with(load_primitives_config().primitives)
    if cfg.stop_on_value and (problem := checkpoint_value_stop_problem(path)):
        raise cli.UsageError("stop_on_value", "true", "false for this checkpoint (`-p stop_on_value:=false`)", problem)
    return runner


def rule_summary(rule: StopRule) -> str:
    """'the episode ends after 10 interactions, at coverage 0.95 or before a move whose Q3 < -2.06'."""
    value = f" or before a move whose Q3 < {rule.q_threshold:g}" if rule.q_threshold is not None else ""
    return f"the episode ends after {rule.max_interactions} interactions, at coverage {rule.target_coverage:g}{value}"
