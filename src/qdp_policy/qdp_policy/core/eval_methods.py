"""The methods an evaluation runs, from their command-line form to a function that acts on an observation.

- `qdp=CKPT`: the SDQN policy, greedy on EVAL_ROTATIONS rotations with the depth correction of the pick; a greedy
  place whose planned motion the primitives would reject gives way to the next-best valid one
  (qdp_policy.core.policy);
- `mvp=CKPT`: the MVP baseline (trained with `method: mvp`), parameters fixed at its `mvp.theta_value`;
  `mvp=CKPT:VALUE` runs it with the parameter fixed at VALUE instead (one of the primitive's values);
- `fixed=CKPT:VALUE`: the same pick and place as `qdp`, with the learnt parameter forced to VALUE;
- `random`: uniform pick on the cloth, uniform place in the workspace, uniform parameter value;
- `scripted`: the corner rule of the demo (qdp_franka_sim.core.scripted), with the median parameter.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from qdp_policy.core.stop import StopRule, rule_label

VALUED = ("qdp", "fixed")
"""The kinds of method with a Q3 per move (the value stop rule, the move floor and the edge margin apply)."""


def parse_method(text: str) -> tuple[str, str, str | None, float | None]:
    """'qdp=path' | 'mvp=path[:value]' | 'fixed=path:value' | 'random' | 'scripted' -> (label, kind, path, value)."""
    kind, _, rest = text.partition("=")
    if kind in ("random", "scripted") and not rest:
        return kind, kind, None, None
    if kind in ("mvp", "fixed") and ":" in rest:
        path, _, value = rest.rpartition(":")
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"method {text!r}: the value after ':' must be a number ({kind}=CKPT:VALUE)") from None
        label = f"mvp({Path(path).stem}, {number:g})" if kind == "mvp" else f"fixed({number:g})"
        return label, kind, path, number
    if kind in ("qdp", "mvp") and rest:
        return f"{kind}({Path(rest).stem})", kind, rest, None
    raise ValueError(f"method {text!r} not understood; use qdp=CKPT, mvp=CKPT, mvp=CKPT:VALUE, fixed=CKPT:VALUE, "
                     "random or scripted")


def make_actor(kind: str, path: str | None, value: float | None, spec_default, workspace,
               min_move_m: float = 0.0, place_margin_m: float = 0.0) -> tuple[Callable, object]:
    """Returns (act(obs, env, rng) -> (goal, theta value, Q3 of the move or NaN), spec). `min_move_m`: the floor on the
    pick-to-place distance of `qdp` and `fixed`; `place_margin_m`: their places' margin from the workspace's
    edge (QdpPolicy)."""
    import torch

    from qdp_policy.core.inference import EVAL_ROTATIONS, PolicyRunner
    from qdp_policy.core.policy import QdpPolicy

    if kind == "mvp":
        # deferred: only an MVP method needs these
        from qdp_common.config import dataclass_from_dict
        from qdp_policy.core.checkpoint import CheckpointError, load_checkpoint, load_net_state
        from qdp_policy.core.mvp import MvpConfig, MvpNet, MvpPolicy, theta_index

        payload = load_checkpoint(Path(path))
        if payload["train_config"].get("method") != "mvp":
            raise CheckpointError(f"{path} is not an MVP checkpoint (trained with method "
                                  f"{payload['train_config'].get('method')!r})")
        mvp_cfg = dataclass_from_dict(MvpConfig, payload["train_config"]["mvp"], f"{path} mvp config")
        net = MvpNet(mvp_cfg)
        load_net_state(net, payload["net"], Path(path))
        spec = payload["action"]
        fixed = mvp_cfg.theta_value if value is None else value
        try:
            index = theta_index(spec, fixed)
        except ValueError as err:
            raise ValueError(f"mvp={path}{'' if value is None else f':{value:g}'}: {err}") from None
        mvp = MvpPolicy(net, mvp_cfg, spec, index, torch.device("cpu"))

        def act(obs, env, rng):
            return mvp.act(obs, rng).goal, fixed, math.nan
        return act, spec
    if kind in ("qdp", "fixed"):
        runner = PolicyRunner.from_checkpoint(path, workspace=workspace, min_move_m=min_move_m,
                                              place_margin_m=place_margin_m)
        policy, spec = runner.policy, runner.spec
        index = None
        if kind == "fixed":
            matches = [i for i, v in enumerate(spec.values) if abs(v - value) < 1e-9]
            if not matches:
                raise ValueError(f"fixed value {value} is not one of {spec.parameter}'s values {list(spec.values)}")
            index = matches[0]

        def act(obs, env, rng):
            def check(goal):  # the goal that will run: with the forced value for `fixed`
                return env.goal_problem(goal if index is None else spec.goal(goal.pick_m, goal.place_m, index))

            a = policy.act(obs, rng, epsilon=0.0, rotations=EVAL_ROTATIONS, correct=True, check=check)
            theta = a.theta if index is None else index
            q = float(a.q_theta[theta]) if a.q_theta is not None else math.nan
            return spec.goal(a.pick_m, a.place_m, theta), spec.values[theta], q
        return act, spec
    spec = spec_default
    if kind == "random":
        from qdp_policy.core.nets import NetConfig, QdpNet

        policy = QdpPolicy(QdpNet(NetConfig(num_theta=spec.num_values)), spec, torch.device("cpu"))

        def act(obs, env, rng):
            a = policy.act(obs, rng, epsilon=1.0)
            return a.goal, spec.values[a.theta], math.nan
        return act, spec
    # deferred, as the other policies' imports: the scripted rule brings pybullet
    from qdp_franka_sim.core.scripted import scripted_corner_action
    from qdp_policy.core.actions import median_value

    mid = median_value(spec.values)
    idx = list(spec.values).index(mid)

    def act(obs, env, rng):
        pick, place = scripted_corner_action(env.world)
        place = np.array([*workspace.clip_xy(place[0], place[1]), 0.0])
        pick = np.array([pick[0], pick[1], max(float(pick[2]), 0.0)])
        return spec.goal(pick, place, idx), mid, math.nan
    return act, spec


def method_label(text: str, min_move_m: float, place_margin_m: float, rule: StopRule) -> str:
    """The method's name in the evaluation's files: its label with the move floor, the edge margin and the stop
    rule that applied to it, e.g. `qdp(qdp_policy, move >= 0.1 m, target 0.95)`."""
    label, kind, _path, _value = parse_method(text)
    if min_move_m > 0.0 and kind in VALUED:
        label = f"{label[:-1]}, move >= {min_move_m:g} m)"
    if place_margin_m > 0.0 and kind in VALUED:
        label = f"{label[:-1]}, edge >= {place_margin_m:g} m)"
    return rule_label(label, rule, kind in VALUED)
