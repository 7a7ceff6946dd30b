"""Localhost-only DDS settings: every process that starts a ROS context must apply them first.

This machine has no network but loopback, and FastDDS's defaults send discovery multicast out of every
interface. `ensure_localhost_dds()` must run before `rclpy.init()` (the middleware reads the
environment when the context and its participant are created).
"""

from __future__ import annotations

import os
import shlex
from collections.abc import MutableMapping
from pathlib import Path

from qdp_common import cli
from qdp_common.paths import config_dir

DISCOVERY_RANGE_VAR = "ROS_AUTOMATIC_DISCOVERY_RANGE"
PROFILES_FILE_VAR = "FASTRTPS_DEFAULT_PROFILES_FILE"
LOCALHOST = "LOCALHOST"
PROFILE_FILE_NAME = "fastdds_localhost.xml"


class DdsEnvironmentError(RuntimeError):
    """The environment asks for DDS discovery beyond localhost, which this project forbids."""


def fastdds_profile_path() -> Path:
    """Path of the project's FastDDS profile (SHM 32 MiB segments + UDPv4 on 127.0.0.1 only)."""
    path = config_dir() / PROFILE_FILE_NAME
    if not path.is_file():
        raise FileNotFoundError(f"FastDDS profile {path} is missing; restore config/{PROFILE_FILE_NAME}")
    return path


def ensure_localhost_dds(env: MutableMapping[str, str] = os.environ) -> None:
    """Restrict DDS discovery to this host in `env` (default: this process's environment).

    Sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (an existing other value is an error, never
    overridden silently) and FASTRTPS_DEFAULT_PROFILES_FILE to the project's profile unless set.
    """
    current = env.get(DISCOVERY_RANGE_VAR)
    if current is not None and current != LOCALHOST:
        raise DdsEnvironmentError(
            f"{DISCOVERY_RANGE_VAR}={current!r}, but qdp only runs DDS on localhost (this machine forbids "
            f"discovery beyond loopback); unset it or set {DISCOVERY_RANGE_VAR}={LOCALHOST}"
        )
    env[DISCOVERY_RANGE_VAR] = LOCALHOST
    if not env.get(PROFILES_FILE_VAR):
        env[PROFILES_FILE_VAR] = str(fastdds_profile_path())


@cli.entry_point("qdp_dds_env")
def main(argv: list[str] | None = None) -> int:
    """Print the localhost DDS settings as shell exports: `eval "$(qdp_dds_env)"`."""
    parser = cli.ArgumentParser(prog="qdp_dds_env", description=main.__doc__)
    parser.parse_args(argv)
    env: dict[str, str] = {k: os.environ[k] for k in (DISCOVERY_RANGE_VAR, PROFILES_FILE_VAR) if k in os.environ}
    try:
        ensure_localhost_dds(env)
    except (DdsEnvironmentError, FileNotFoundError) as exc:  # the environment, not an argument: exit code 1
        raise cli.RunError(str(exc)) from exc
    if not Path(env[PROFILES_FILE_VAR]).is_file():
        raise cli.RunError(f"{PROFILES_FILE_VAR}={env[PROFILES_FILE_VAR]!r} is not a file; unset it (the project's "
                           f"config/{PROFILE_FILE_NAME} is used) or name an existing FastDDS profile")
    if cli.check_only():
        return cli.checked("qdp_dds_env")
    for key in (DISCOVERY_RANGE_VAR, PROFILES_FILE_VAR):
        print(f"export {key}={shlex.quote(env[key])}")
    return 0
