"""arm_container: sim_node and primitives_node in one process, their 1 kHz lockstep passed in memory.

Over DDS every control step is a round trip between two Python processes (`control/joint_state` out,
`control/torque_command` back), which costs about as much as the physics step itself (README, "The node
graph"). A real Panda's impedance controller runs in the same process as its hardware interface
(ros2_control's controller manager); this container does the same for the simulated one. Both nodes are the
unchanged node classes, each with its own name, parameters, topics, services and action; only the two lockstep
topics are replaced by in-process queues (`LocalTopic`), connected through each node's lockstep port
(`lockstep_port()`, qdp_common.ros.lockstep) and pumped between executor turns by `LockstepLink`. The messages
passed are the same JointState objects, so stamps, the stale-command resync, the timeouts and the brakes work
as over DDS. Everything else (/clock, joint_states, cloth/points, episode, franka_gripper's grasp, move and homing
actions, primitive_goal, execute_primitive, primitive_status) stays on DDS for the other nodes.

    arm_container [--controller internal|external] [--sim-param KEY:=VALUE ...] [--primitives-param KEY:=VALUE ...]
                  [--controller-param KEY:=VALUE ...] [--ros-args ...]

`--controller external` hosts the robot instead: sim_node and the stand-in of its Cartesian impedance controller
(qdp_primitives.ros.standin_controller, node `cartesian_impedance_example_controller`), their 1 kHz lockstep in
memory; primitives_node then runs as a process of its own and streams pose targets to the stand-in over DDS, as
it would to a real Franka's controller. `--controller-param` overrides one of the stand-in's parameters.

The `--ros-args` params files are keyed by node name (sim_node, primitives_node), so config/sim.yaml,
config/primitives.yaml and config/bringup.yaml can all be given; `--sim-param` / `--primitives-param` are
`-p` overrides for one node only (a plain `-p` would reach both, and each rejects the other's parameters).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import deque
from collections.abc import Callable

from qdp_common import cli
from qdp_common.ros.lockstep import LockstepPort
from qdp_common.ros.params import ParametersChecked
from qdp_common.ros.runner import node_arguments, run_node

PROG = "arm_container"

QUEUE_DEPTH = 10
"""Messages a LocalTopic keeps (the lockstep QoS's depth); the loop has at most one in flight."""


class LocalTopic:
    """Stands in for the Publisher of one lockstep topic: `publish` queues the message for the one subscriber
    callback in this process, which `LockstepLink.pump` calls (after the observers, if any)."""

    def __init__(self, topic_name: str, callback: Callable[[object], None]) -> None:
        self.topic_name = topic_name
        self.callback = callback
        self.observers: list[Callable[[object], None]] = []
        self.queue: deque = deque(maxlen=QUEUE_DEPTH)

    def publish(self, msg: object) -> None:
        self.queue.append(msg)

    def deliver(self) -> None:
        """Hand the oldest queued message to the observers, then to the subscriber."""
        msg = self.queue.popleft()
        for observe in self.observers:
            observe(msg)
        self.callback(msg)


class LockstepLink:
    """Moves `control/joint_state` from the sim to the controller and `control/torque_command` back, in memory,
    through the two nodes' lockstep ports (`lockstep_port()`); their DDS endpoints of the lockstep are removed,
    so no other process can inject torques into the loop."""

    def __init__(self, sim: LockstepPort, controller: LockstepPort) -> None:
        if (sim.out_topic, sim.in_topic) != (controller.in_topic, controller.out_topic):
            raise ValueError(f"the lockstep ports do not face each other: the sim publishes {sim.out_topic} and "
                             f"listens on {sim.in_topic}, the controller publishes {controller.out_topic} and "
                             f"listens on {controller.in_topic} (are the two nodes in different namespaces?)")
        self.state = LocalTopic(sim.out_topic, controller.receive)
        self.command = LocalTopic(controller.out_topic, sim.receive)
        sim.go_local(self.state)
        controller.go_local(self.command)
        # What the sim offered before the link existed went to the DDS publisher just removed: offer it again and
        # hand it over now, so that the controller knows the arm before its first goal can arrive.
        sim.offer()
        controller.offer()
        self.pump(0.0)

    def observe_states(self, callback: Callable[[object], None]) -> None:
        """Call `callback(msg)` with every joint state passed to the controller, before the controller sees it."""
        self.state.observers.append(callback)

    def pump(self, budget_s: float) -> bool:
        """Deliver queued messages, alternately, for up to `budget_s` of wall time; True if some are left."""
        deadline = time.perf_counter() + budget_s
        while True:
            moved = False
            for topic in (self.state, self.command):
                if topic.queue:
                    topic.deliver()
                    moved = True
            if not moved:
                return False
            if time.perf_counter() >= deadline:
                return bool(self.state.queue or self.command.queue)


def _override(text: str) -> str:
    """type= of a --sim-param / --primitives-param: KEY:=VALUE (the node checks KEY and VALUE)."""
    key, sep, _value = text.partition(":=")
    if not sep or not key.strip():
        raise cli.Refused(text, "KEY:=VALUE", f"parameter override {text!r} must look like KEY:=VALUE")
    return text


def _node_args(params: list[str]) -> list[str]:
    return ["--ros-args", *(a for p in params for a in ("-p", p))]


def _controller(text: str) -> str:
    """type= of --controller: internal or external."""
    if text not in ("internal", "external"):
        raise cli.Refused(text, "internal or external", f"--controller {text!r} is not a controller mode")
    return text


def _paired_with_sim(make_partner, sim_args: list[str], link: list[LockstepLink], note: str) -> list:
    """The partner node (`make_partner()`) made first, then sim_node, their 1 kHz lockstep linked in memory: the
    partner's subscriptions (goals, episode) then match while sim_node crumples the cloth, as they do when the two
    start as separate processes, so a goal sent once the episode is out is not lost to a subscription still being
    matched. Under QDP_CHECK_ONLY=1 sim_node's parameters are checked too (it stops in turn)."""
    # deferred: sim_node brings pybullet: loaded only once the arguments are known to be good
    from qdp_franka_sim.ros.sim_node import SimNode

    try:
        partner = make_partner()
    except ParametersChecked:
        SimNode(cli_args=sim_args)
        raise
    try:
        sim = SimNode(cli_args=sim_args)
    except BaseException:
        partner.destroy_node()
        raise
    link.append(LockstepLink(sim.lockstep_port(), partner.lockstep_port()))
    partner.get_logger().info(note.format(partner=partner))
    return [sim, partner]


EXTERNAL_PUMP_BUDGET_S = 0.001
"""External mode: the longest the in-memory lockstep runs between two executor turns [s], one control step of the
sim at real time, so that a pose target arriving over DDS is applied within about a step (internal mode's 20 ms
budget delayed it by up to 20 steps)."""


def _run_robot(argv: list[str], sim_args: list[str], controller_args: list[str]) -> int:
    """External mode: sim_node and the stand-in of the robot's Cartesian controller, their lockstep in memory."""
    link: list[LockstepLink] = []

    def robot() -> list:
        # deferred: the stand-in brings pinocchio: loaded once the arguments are known to be good
        from qdp_primitives.ros.standin_controller import StandInController

        return _paired_with_sim(lambda: StandInController(cli_args=controller_args), sim_args, link,
                                "in arm_container with sim_node: the robot's Cartesian impedance controller "
                                "takes its targets on {partner.target_sub.topic_name}")

    # The robot's targets come over DDS: an executor turn at least every control step applies each one on time.
    return run_node(robot, argv, pump=lambda budget_s: link[0].pump(budget_s), prog=PROG, own_arguments=True,
                    pump_budget_s=EXTERNAL_PUMP_BUDGET_S)


def main(argv: list[str] | None = None) -> int:
    """Entry point of `arm_container` (`ros2 run qdp_bringup arm_container`); argv as sys.argv (argv[0] the
    program)."""
    argv = list(sys.argv if argv is None else argv)

    @cli.entry_point(PROG)
    def parse(_argv: list[str] | None) -> argparse.Namespace:
        parser = cli.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
        parser.add_argument("--sim-param", action="append", default=[], metavar="KEY:=VALUE", type=_override,
                            help="a parameter override for sim_node only (repeatable)")
        parser.add_argument("--primitives-param", action="append", default=[], metavar="KEY:=VALUE",
                            type=_override, help="a parameter override for primitives_node only (repeatable)")
        parser.add_argument("--controller", type=_controller, default="internal", metavar="internal|external",
                            help="internal: sim_node with primitives_node (its torques); external: sim_node with the "
                                 "stand-in of the robot's Cartesian controller (default internal)")
        parser.add_argument("--controller-param", action="append", default=[], metavar="KEY:=VALUE",
                            type=_override, help="a parameter override for the stand-in only (repeatable)")
        return parser.parse_args(node_arguments(argv))

    options = parse(argv)
    if isinstance(options, int):  # refused (2) or --help (0), its line printed
        return options
    sim_args, primitives_args = _node_args(options.sim_param), _node_args(options.primitives_param)
    if options.controller == "external":
        return _run_robot(argv, sim_args, _node_args(options.controller_param))
    link: list[LockstepLink] = []

    def arm_container() -> list:
        # deferred: primitives_node brings pinocchio: loaded only once the arguments are known to be good
        from qdp_primitives.ros.primitives_node import PrimitivesNode

        return _paired_with_sim(lambda: PrimitivesNode(cli_args=primitives_args), sim_args, link,
                                "in arm_container with sim_node: the 1 kHz lockstep runs in memory")

    return run_node(arm_container, argv, pump=lambda budget_s: link[0].pump(budget_s), prog=PROG,
                    own_arguments=True)


if __name__ == "__main__":
    raise SystemExit(main())
