# What docs/results.md shows: `qdp_report results` reads this file and each evaluation's episodes.csv below it
# (moves.csv beside it holds what the executor saw per move, for `qdp_compare --executor`). An evaluation's
# folder is what its command writes (only episodes.csv and moves.csv are kept here).
intro: |
  Every number on this page is computed by `qdp_report results` from the per-episode CSVs under `results/`,
  written by the `qdp_evaluate` commands shown with each evaluation; the checkpoints and the commands that
  trained them are listed in [models/README.md](../models/README.md). The protocol is the paper's: seeded
  held-out cloths (normal: seeds 2 000 000 + i, large: 3 000 000 + i, Table I sizes: 4-6 000 000 + i; training
  uses other seeds), crumpled afresh from their seed so every method starts from the same cloth, 10
  interactions, coverage over the cloth's flat area. Improvement = max coverage - start coverage. The
  evaluations ran the fast gripper (the kinematic gripper follows the planned Cartesian path) unless they say
  they ran the arm, on the evaluation physics of config/train.yaml
  (12 x 12 cloth, dt 2.5 ms), on a 2-core x86_64 CPU machine (Debian 12, torch 2.13.0 CPU).
set_order: [train, train_mixed, normal, mixed, folded, large, towel, napkin, chequered_rag]
evaluations:
  pnp_normal:
    title: "Pick-and-place on 10 normal cloths: the shipped policy, its h fixed, random"
    about: |
      `qdp(qdp_policy)` is the shipped policy (4 000 environment steps on the 8 x 8 training physics, choosing
      the lift height h of 0.1-0.5 m; t fixed at 10 s). `fixed(V)` is the same checkpoint's pick and place with
      h forced to V m: 0.5 m is the sub-optimal value of the paper's comparison, 0.1 m the policy's own median,
      0.2 m the best fixed value searched on training cloths (the search below); fixed(0.2) ran as its own
      `qdp_evaluate` and is joined here (an episode depends only on its method, set and cloth index).
      `random` picks uniformly on the cloth, places uniformly in the workspace and draws h uniformly. The policy
      chose h = 0.1 m for every move of these episodes (the parameter table below), so its episodes are those of
      `fixed(0.1)`: it learnt one fixed height, not a height per state.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_policy.pt fixed=models/qdp_policy.pt:0.5 fixed=models/qdp_policy.pt:0.1 fixed=models/qdp_policy.pt:0.2 random --sets normal --count 10 --out results/pnp_normal
  drag_normal:
    title: "Drag on 10 normal cloths: QDP choosing the duration against MVP at QDP's median, equal budgets"
    about: |
      Both networks saw 1 000 environment steps (3 490 updates) of the same recipe (config/train.yaml with the
      drag and the coverage-change reward; MVP with config/train_mvp.yaml). QDP chooses the drag's duration
      t of 10-15 s; MVP, as in the paper's protocol, runs at the median t QDP proposes (12 s), at which it was
      trained.
    parameter: drag duration t [s]
    command: |
      qdp_evaluate --methods qdp=models/qdp_drag_delta_1k.pt mvp=models/mvp_drag_delta_t12_1k.pt:12 --sets normal --count 10 --set action.primitive=drag --set action.parameter=duration_s --out results/drag_normal
  fixed_search_train:
    title: "The best fixed lift height, searched on 10 training cloths: the shipped policy's pick and place with h fixed"
    about: |
      Every value of the lift-height set with the shipped checkpoint's pick and place (`fixed(V)`), on cloths of
      the training distribution that no evaluation uses (the `train` set), so that the best fixed value is chosen
      on other cloths than those it is compared on. Each value ran as its own `qdp_evaluate` (an episode depends
      only on its method, set and cloth index, tested), and this folder joins the five.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods fixed=models/qdp_policy.pt:0.1 fixed=models/qdp_policy.pt:0.2 fixed=models/qdp_policy.pt:0.3 fixed=models/qdp_policy.pt:0.4 fixed=models/qdp_policy.pt:0.5 --sets train --count 10 --out results/fixed_search_train
  table1:
    title: "The paper's Table I cloth sizes (towel, napkin, chequered rag), 2 cloths each"
    about: |
      The sizes of the paper's three real cloths with the sim's randomised materials (no real cloth here), the
      shipped pick-and-place policy against random.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_policy.pt random --sets towel napkin chequered_rag --count 2 --out results/table1
  pnp_arm:
    title: "The shipped policy executed by the arm, on normal cloths 0-6"
    about: |
      The same policy and cloths as the pick-and-place evaluation above, each move executed by the Panda under
      Cartesian impedance control at 1 kHz (physics at 1 ms) through `ArmExecutor`, which drives the
      `PrimitiveRun` primitives_node executes in the graph. Each cloth is crumpled in place with the fast
      gripper's physics step before the arm is added, so both executors start from the same cloth; the policy
      sees the arm filtered out of its images, as policy_node does. The episodes are independent of how they are
      split over processes (tested), and this folder joins cloths 0-2 and 3-6 run separately.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_policy.pt --sets normal --count 7 --with-arm --workers 2 --out results/pnp_arm
  stop_tuning:
    title: "The stop rule's threshold: the shipped policy on 8 training cloths, deployed as the graph runs it"
    about: |
      Cloths from the training distribution that no evaluation uses (the `train` set, seeds 1 000 000 + i), on the
      graph's physics (config/bringup.yaml over config/sim.yaml: a 12 x 12 cloth at dt 1 ms, crumpled at 1 ms,
      a 3 cm grasp radius), each move executed by the arm, every move made. `qdp_compare results/stop_tuning
      --choose-stop-q --target-coverage 0.95` chooses the threshold on these episodes: every threshold that
      stops any move lowers their mean final coverage (0.851 with none; the next candidate, -0.89, gives 0.846), so
      the one chosen, -2.06, stops none of them. It is policy_node's `stop_q_threshold`.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_policy.pt --sets train --count 8 --with-arm --set sim.time_step_s=0.001 --set sim.grasp_radius_m=0.03 --out results/stop_tuning
  deploy_shipped:
    title: "Deployed: the shipped policy on the graph's physics, executed by the arm, every move made"
    about: |
      What the node graph does, on 10 normal evaluation cloths: the graph's physics (a 12 x 12 cloth at dt 1 ms,
      crumpled at 1 ms before the arm is added, a 3 cm grasp radius), each move executed by the Panda under
      Cartesian impedance control at 1 kHz through `ArmExecutor`, which drives the `PrimitiveRun` primitives_node
      executes in the graph, and the policy seeing the arm filtered out of its images, as policy_node does. No
      stop rule: all 10 moves are made.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_policy.pt --sets normal --count 10 --with-arm --set sim.time_step_s=0.001 --set sim.grasp_radius_m=0.03 --out results/deploy_shipped
  deploy_shipped_stop:
    title: "Deployed with policy_node's stop rule: target coverage 0.95, stop before a move whose Q3 < -2.06"
    derived_from: deploy_shipped
    stop: {max_interactions: 10, target_coverage: 0.95, q_threshold: -2.06}
    about: |
      The episodes above ended by the rule policy_node applies (config/policy.yaml): once a move has brought the
      coverage to 0.95, or before a move whose Q3 is below the threshold chosen on training cloths. The moves
      before a stop are the same moves, so `qdp_report results` cuts the episodes above where the rule ends them
      (qdp_policy.core.stop.truncate); the command below runs the rule live, and its run on cloths 3 and 4 (the
      two the rule ends early, results/deploy_stop_check) gives these episodes (tests/test_policy_stop.py).
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_policy.pt --sets normal --count 10 --with-arm --set sim.time_step_s=0.001 --set sim.grasp_radius_m=0.03 --stop-q -2.06 --target-coverage 0.95 --out results/deploy_shipped_stop
  deploy_stop_check:
    title: "The stop rule run live on the arm: deployed cloths 3 and 4"
    about: |
      policy_node's rule in `qdp_evaluate`, on the two deployed cloths it ends early (both at the target coverage):
      the same moves as with every move made, up to the stop (tests/test_policy_stop.py compares them with the
      deployment row above).
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_policy.pt --sets normal --first-index 3 --count 2 --with-arm --set sim.time_step_s=0.001 --set sim.grasp_radius_m=0.03 --stop-q -2.06 --target-coverage 0.95 --out results/deploy_stop_check
  deploy_retrained:
    title: "Deployed: the shipped policy continued on the graph's physics, executed by the arm, every move made"
    about: |
      `qdp_policy_deploy` is the shipped policy continued with `--init-from` on the graph's physics (12 x 12, dt
      1 ms, 3 cm grasp radius, the fast gripper executing; config/train_deploy.yaml) for 150 environment steps
      and 348 updates (models/README.md). Evaluated as the shipped policy is above: the same cloths, physics and
      arm, every move made.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_policy_deploy.pt --sets normal --count 10 --with-arm --set sim.time_step_s=0.001 --set sim.grasp_radius_m=0.03 --workers 2 --out results/deploy_retrained
  deploy_retrained_stop:
    title: "The continued policy deployed with policy_node's stop rule (target 0.95, Q3 < -2.06)"
    derived_from: deploy_retrained
    stop: {max_interactions: 10, target_coverage: 0.95, q_threshold: -2.06}
    about: |
      The episodes above cut where policy_node's rule, as configured for the shipped policy (config/policy.yaml),
      would end them. The threshold was chosen on the shipped policy's training-cloth episodes, not this one's.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_policy_deploy.pt --sets normal --count 10 --with-arm --set sim.time_step_s=0.001 --set sim.grasp_radius_m=0.03 --stop-q -2.06 --target-coverage 0.95 --out results/deploy_retrained_stop
  pnp_retrained:
    title: "The continued policy on the fast-gripper evaluation (10 normal cloths)"
    about: |
      `qdp_policy_deploy` on the pick-and-place evaluation's cloths and physics (config/train.yaml: 12 x 12, dt
      2.5 ms, 4.5 cm grasp radius, the fast gripper), paired with the shipped policy's episodes there.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_policy_deploy.pt --sets normal --count 10 --out results/pnp_retrained
  theta_search_mixed:
    title: "The best fixed lift height for mixed sizes, searched on 4 train_mixed cloths with qdp_theta's pick and place"
    about: |
      `qdp_theta` is QDP trained where the lift height matters (config/train_theta.yaml: 3 000 environment steps
      on the 8 x 8 training physics, starts of all five size presets, one in five folded, theta explored on its
      own, a theta-net that sees the place; models/README.md). Every value of the height set with its pick and
      place (`fixed(V)`), and the policy itself, on cloths of its training distribution that no evaluation uses
      (`train_mixed`: cloth i of size preset i % 5), so the fixed value compared with it below is chosen on other
      cloths than those it is judged on. Each method ran as its own `qdp_evaluate` (an episode depends only on its
      method, set and cloth index, tested), and this folder joins the six. The best, 0.2 m (+34.7 pp), is level with
      0.1 m (+34.7 pp).
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods fixed=models/qdp_theta.pt:0.1 fixed=models/qdp_theta.pt:0.2 fixed=models/qdp_theta.pt:0.3 fixed=models/qdp_theta.pt:0.4 fixed=models/qdp_theta.pt:0.5 qdp=models/qdp_theta.pt --sets train_mixed --count 4 --out results/theta_search_mixed
  theta_mixed:
    title: "Mixed sizes, 40 cloths: qdp_theta choosing h per state against its own pick and place at the best fixed h (0.2 m)"
    about: |
      The size mixture, where the headroom bench found the largest headroom for h (+5.9 pp, 95 % interval
      +1.4..+7.1, over the best fixed value on the scripted rule's moves). `mixed` cloth i is of size preset i % 5,
      crumpled from its own seed. `fixed(0.2)` is qdp_theta's pick and place with h forced to the value searched on
      `train_mixed` above. The paired difference of the improvement spreads by 16 pp per cloth (sd), so resolving 3 pp at two standard errors with 80 % power needs about 220 cloths
      ((2.8 x 16 / 3)^2); 40 is what this machine ran. Each method ran as its own
      `qdp_evaluate` on cloths 0-19 and 20-39, and this folder joins the four.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_theta.pt fixed=models/qdp_theta.pt:0.2 --sets mixed --count 40 --out results/theta_mixed
  theta_normal:
    title: "qdp_theta on the 10 normal cloths of the pick-and-place evaluation"
    about: |
      The policy trained on mixed sizes, on the normal cloths and physics the shipped policy is evaluated on above,
      paired with the shipped policy's episodes there. Cloths 0-4 and 5-9 ran as two `qdp_evaluate`, joined here.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_theta.pt --sets normal --count 10 --out results/theta_normal
  deploy_theta:
    title: "Deployed: qdp_theta on the graph's physics, executed by the arm, every move made"
    about: |
      The policy trained on mixed sizes (models/qdp_theta.pt) deployed as the shipped policy is above: the same 10
      normal cloths, the graph's physics (12 x 12, dt 1 ms, 3 cm grasp radius), the Panda under impedance control
      through `ArmExecutor`, the arm filtered out of its images (the kinematic self-filter), every move made. No
      stop threshold was chosen for it. Cloths 0-4 and 5-9 ran as two `qdp_evaluate`, joined here.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_theta.pt --sets normal --count 10 --with-arm --set sim.time_step_s=0.001 --set sim.grasp_radius_m=0.03 --out results/deploy_theta
  stop_tuning_theta:
    title: "qdp_theta's stop threshold: 8 training cloths, deployed as the graph runs it"
    about: |
      The `train` cloths of stop_tuning (seeds 1 000 000 + i), on the graph's physics (12 x 12 at dt 1 ms, a 3 cm
      grasp radius), each move executed by the arm, every move made, with qdp_theta. `qdp_compare
      results/stop_tuning_theta --choose-stop-q --target-coverage 0.95` chooses the threshold that keeps the
      highest mean final coverage on these episodes: Q3 < 1.2074 (final 0.485 against 0.452 with every move made;
      the max falls from 0.612 to 0.489, since the rule stops early on most cloths). Each cloth ran as its own
      `qdp_evaluate`, joined here.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_theta.pt --sets train --count 8 --with-arm --set sim.time_step_s=0.001 --set sim.grasp_radius_m=0.03 --out results/stop_tuning_theta
  deploy_theta_stop:
    title: "qdp_theta deployed with its own stop rule (target 0.95, Q3 < 1.2074)"
    derived_from: deploy_theta
    stop: {max_interactions: 10, target_coverage: 0.95, q_threshold: 1.2074}
    about: |
      The deployed episodes of qdp_theta above cut where policy_node's rule would end them with the threshold
      chosen for qdp_theta on its training-cloth episodes (stop_tuning_theta), as `-p checkpoint:=models/qdp_theta.pt
      -p stop_q_threshold:=1.2074` runs it.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_theta.pt --sets normal --count 10 --with-arm --set sim.time_step_s=0.001 --set sim.grasp_radius_m=0.03 --stop-q 1.2074 --target-coverage 0.95 --out results/deploy_theta_stop
  theta_mvp_mixed:
    title: "Mixed sizes, the same 40 cloths: MVP trained at the searched height (0.2 m) with qdp_theta's environment steps"
    about: |
      The paper's comparison: MVP learns the pick and place with the lift height fixed, here at the best fixed
      height searched on train_mixed above (0.2 m), trained as qdp_theta was in all else (config/train_mvp_theta.yaml:
      its starts, physics and 3 000 environment steps; models/README.md), on the 40 mixed cloths of theta_mixed.
      Cloths 0-19 and 20-39 ran as two `qdp_evaluate`, joined here.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods mvp=models/mvp_theta.pt --sets mixed --count 40 --out results/theta_mvp_mixed
  theta_mvp_normal:
    title: "MVP at 0.2 m (mvp_theta) on the 10 normal cloths of the pick-and-place evaluation"
    about: |
      The MVP baseline above on the normal cloths and physics qdp_theta and the shipped policy are evaluated on.
      Cloths 0-4 and 5-9 ran as two `qdp_evaluate`, joined here.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods mvp=models/mvp_theta.pt --sets normal --count 10 --out results/theta_mvp_normal
  theta_branches_search:
    title: "The best fixed lift height for qdp_theta_branches, searched on the same 4 train_mixed cloths"
    about: |
      `qdp_theta_branches` is qdp_theta continued for 1 000 environment steps with the simulator's
      counterfactuals: every episode's first move also ran with the four other heights from its rebuilt start
      (config/train_theta_branches.yaml, `theta_branches`; models/README.md). Every value of the height set with
      its pick and place, and the policy itself, on the train_mixed cloths the first search used. The best,
      0.1 m (+30.0 pp), is level with 0.2 m (+29.4 pp).
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods fixed=models/qdp_theta_branches.pt:0.1 fixed=models/qdp_theta_branches.pt:0.2 fixed=models/qdp_theta_branches.pt:0.3 fixed=models/qdp_theta_branches.pt:0.4 fixed=models/qdp_theta_branches.pt:0.5 qdp=models/qdp_theta_branches.pt --sets train_mixed --count 4 --out results/theta_branches_search
  theta_branches_mixed:
    title: "Mixed sizes, 120 cloths: qdp_theta_branches choosing h per state against its own pick and place at its best fixed h (0.1 m) and at the runner-up (0.2 m)"
    about: |
      The target's comparison for the policy trained with every height's outcome from its first states, on the
      40 mixed cloths of theta_mixed and the next 80. `fixed(0.1)` is its pick and place with h forced to the
      value searched for it on train_mixed above; `fixed(0.2)`, level with it there (0.6 pp apart on 4 cloths), is
      the value searched for qdp_theta, run too so that the verdict does not rest on a 4-cloth choice. On cloths
      0-39 qdp and fixed(0.1) ran as one `qdp_evaluate` and fixed(0.2) as another; cloths 40-119 ran as four
      20-cloth `qdp_evaluate`s of all three (`--first-index 40`, 60, 80, 100); this folder joins the six. The
      paired difference against fixed(0.1) spreads by 17 pp per cloth (sd), so resolving 3 pp at two
      standard errors with 80 % power needs about 255 cloths ((2.8 x 17 / 3)^2); 120 is what this machine
      ran.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_theta_branches.pt fixed=models/qdp_theta_branches.pt:0.1 fixed=models/qdp_theta_branches.pt:0.2 --sets mixed --count 120 --out results/theta_branches_mixed
  theta_branches_normal:
    title: "qdp_theta_branches on the 10 normal cloths of the pick-and-place evaluation"
    about: |
      The policy trained with branches on mixed sizes, on the normal cloths and physics the shipped policy is
      evaluated on, paired with the shipped policy's episodes there.
    parameter: lift height h [m]
    command: |
      qdp_evaluate --methods qdp=models/qdp_theta_branches.pt --sets normal --count 10 --out results/theta_branches_normal
claims:
  - claim: "QDP beats the best fixed θ, trained with every height's outcome from its first states: qdp_theta_branches against its best fixed h searched on train_mixed (0.1 m), mixed sizes"
    budget: "equal (one checkpoint)"
    evaluation: theta_branches_mixed
    a: qdp(qdp_theta_branches)
    b: fixed(0.1)
    target_pp: 3
  - claim: "The same against the search's runner-up h (0.2 m, the best fixed h searched for qdp_theta)"
    budget: "equal (one checkpoint)"
    evaluation: theta_branches_mixed
    a: qdp(qdp_theta_branches)
    b: fixed(0.2)
    target_pp: 3
  - claim: "qdp_theta_branches is not worse than the shipped policy on normal cloths"
    budget: "equal (4 000 steps each)"
    evaluation: theta_branches_normal
    a: qdp(qdp_theta_branches)
    evaluation_b: pnp_normal
    b: qdp(qdp_policy)
    target_pp: 0
  - claim: "QDP beats the best fixed θ: choosing h per state against the best fixed h searched on train_mixed cloths (0.2 m), mixed sizes"
    budget: "equal (one checkpoint)"
    evaluation: theta_mixed
    a: qdp(qdp_theta)
    b: fixed(0.2)
    target_pp: 3
  - claim: "QDP choosing h per state beats MVP trained at the searched h (0.2 m) with the same steps, mixed sizes"
    budget: "equal (3 000 steps each)"
    evaluation: theta_mixed
    a: qdp(qdp_theta)
    evaluation_b: theta_mvp_mixed
    b: mvp(mvp_theta)
    target_pp: 3
  - claim: "QDP choosing h per state against MVP at 0.2 m, normal cloths"
    budget: "equal (3 000 steps each)"
    evaluation: theta_normal
    a: qdp(qdp_theta)
    evaluation_b: theta_mvp_normal
    b: mvp(mvp_theta)
    target_pp: 0
  - claim: "The policy trained on mixed sizes is not worse than the shipped policy on normal cloths"
    budget: "3 000 vs 4 000 steps"
    evaluation: theta_normal
    a: qdp(qdp_theta)
    evaluation_b: pnp_normal
    b: qdp(qdp_policy)
    target_pp: 0
  - claim: "P-n-P: choosing h beats a fixed sub-optimal h (0.5 m)"
    budget: "equal (one checkpoint)"
    evaluation: pnp_normal
    a: qdp(qdp_policy)
    b: fixed(0.5)
    target_pp: 15
  - claim: "P-n-P: QDP beats random"
    budget: "4 000 steps vs none"
    evaluation: pnp_normal
    a: qdp(qdp_policy)
    b: random
    target_pp: 20
  - claim: "P-n-P: choosing h against the best fixed h searched on training cloths (0.2 m)"
    budget: "equal (one checkpoint)"
    evaluation: pnp_normal
    a: qdp(qdp_policy)
    b: fixed(0.2)
    target_pp: 0
  - claim: "Drag: QDP choosing t beats MVP at QDP's median t"
    budget: "equal (1 000 steps each)"
    evaluation: drag_normal
    a: qdp(qdp_drag_delta_1k)
    b: mvp(mvp_drag_delta_t12_1k, 12)
    target_pp: 5
  - claim: "Table I sizes: QDP beats random"
    budget: "4 000 steps vs none"
    evaluation: table1
    a: qdp(qdp_policy)
    b: random
    target_pp: 20
  - claim: "The arm is no more than 5 pp below the fast gripper (same policy, same starts)"
    budget: "one checkpoint"
    evaluation: pnp_arm
    a: qdp(qdp_policy)
    evaluation_b: pnp_normal
    b: qdp(qdp_policy)
    target_pp: -5
  - claim: "Stop rule: the final coverage kept, against every move made"
    budget: "one checkpoint"
    evaluation: deploy_shipped_stop
    a: qdp(qdp_policy, stop Q3 < -2.06, target 0.95)
    evaluation_b: deploy_shipped
    b: qdp(qdp_policy)
    metric: final
    target_pp: 0
  - claim: "Stop rule: the max coverage no lower than with every move made"
    budget: "one checkpoint"
    evaluation: deploy_shipped_stop
    a: qdp(qdp_policy, stop Q3 < -2.06, target 0.95)
    evaluation_b: deploy_shipped
    b: qdp(qdp_policy)
    metric: max
    target_pp: 0
  - claim: "qdp_theta's own stop rule: the final coverage kept, against every move made"
    budget: "one checkpoint"
    evaluation: deploy_theta_stop
    a: qdp(qdp_theta, stop Q3 < 1.2074, target 0.95)
    evaluation_b: deploy_theta
    b: qdp(qdp_theta)
    metric: final
    target_pp: 0
  - claim: "Continued on the deployment physics: the max coverage deployed, against the shipped policy"
    budget: "4 150 vs 4 000 steps"
    evaluation: deploy_retrained
    a: qdp(qdp_policy_deploy)
    evaluation_b: deploy_shipped
    b: qdp(qdp_policy)
    metric: max
    target_pp: 0
  - claim: "Continued on the deployment physics: the final coverage deployed, against the shipped policy"
    budget: "4 150 vs 4 000 steps"
    evaluation: deploy_retrained
    a: qdp(qdp_policy_deploy)
    evaluation_b: deploy_shipped
    b: qdp(qdp_policy)
    metric: final
    target_pp: 0
  - claim: "Continued on the deployment physics: not worse on the fast-gripper evaluation"
    budget: "4 150 vs 4 000 steps"
    evaluation: pnp_retrained
    a: qdp(qdp_policy_deploy)
    evaluation_b: pnp_normal
    b: qdp(qdp_policy)
    target_pp: 0
measurements:
  headroom:
    kind: headroom
    title: "Headroom: what choosing the parameter per state could gain over the best fixed value"
    about: |
      `bench/adaptation_headroom.py` runs every value of the P-n-P lift height h and of the dynamic mid-point speed
      v from each state twice, the second time with the place moved 3 mm (the replicate), with the fast gripper.
      The pick and place are the scripted corner rule's (crumpled, folded and size-mixed starts) or the shipped
      policy's greedy ones on its own states (a seeded episode replayed to step 1-3; each replay reproduces the
      episode's coverage, checked). H, the cross-validated oracle headroom, is the mean over states of the
      replicate's gain at the first run's best value minus the best fixed value's (chosen on the first runs) mean
      gain on the replicate; its interval is a 95 % bootstrap over cloths that chooses the fixed value anew in
      each resample. Starts: crumpled (`normal` preset), the policy's own states, folded in the world (one corner
      laid towards the opposite one, or along the longer edge, so the rest shape stays flat), and a mixture of the
      five size presets; seeds 7 000 000 + i, which no training or evaluation uses. Mainly the shipped policy's
      training physics (8 x 8, dt 4 ms, 7 cm grasp radius), with a spot check on the evaluation physics
      (12 x 12, dt 2.5 ms, 4.5 cm). A state whose goal a value's motion could not run is dropped.
    command: |
      .venv/bin/python bench/adaptation_headroom.py --out results/headroom --physics train --parameters lift_height_m --states 12 --episodes 10
      .venv/bin/python bench/adaptation_headroom.py --out results/headroom --resume --physics train --parameters mid_speed_mps --states 8 --episodes 5
      .venv/bin/python bench/adaptation_headroom.py --out results/headroom --resume --physics eval --parameters lift_height_m --distributions crumpled folded --states 5
      .venv/bin/python bench/adaptation_headroom.py --out results/headroom --resume --physics eval --parameters mid_speed_mps --distributions folded --states 5
    csv: headroom/headroom.csv
deployment:
  title: "Deployment: what the graph's episodes keep"
  about: |
    The deployed system as users run it: the shipped policy on the graph's physics with the arm (the evaluations
    `deploy_*` below), per episode the start, the maximum and the final coverage, the moves made, the moves until
    the maximum and the moves that lost coverage, with and without policy_node's stop rule. A person running the
    robot keeps the cloth as the episode ends it, so the final coverage is what counts here; the paper's tables
    report the maximum.
  evaluations: [deploy_shipped, deploy_shipped_stop, deploy_retrained, deploy_retrained_stop, deploy_theta,
                deploy_theta_stop]
  final_gap_target_pp: 5
not_here: |
  Not on this page, because no committed evaluation backs them: QDP against MVP for the shipped pick-and-place
  policy's recipe (one size preset, 4 000 steps) and for the dynamic primitive at equal budgets (no such MVP
  checkpoint is kept; the mixed-size recipe's MVP is above), the architecture
  comparison (U-Net against the F2F- and MVP-style networks), and the large set. Each needs its checkpoints
  trained (models/README.md gives the recipes' form) and its evaluation committed under results/, with a row in
  results/rows.yaml.
