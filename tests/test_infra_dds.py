"""qdp_common.dds and paths: localhost-only discovery and the FastDDS profile."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from qdp_common import paths
from qdp_common.dds import (
    DISCOVERY_RANGE_VAR,
    PROFILES_FILE_VAR,
    DdsEnvironmentError,
    ensure_localhost_dds,
    fastdds_profile_path,
)

REPO = Path(__file__).resolve().parents[1]
NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def test_sets_localhost_range_and_profile_in_an_empty_env() -> None:
    env: dict[str, str] = {}
    ensure_localhost_dds(env)
    assert env[DISCOVERY_RANGE_VAR] == "LOCALHOST"
    assert Path(env[PROFILES_FILE_VAR]) == REPO / "config" / "fastdds_localhost.xml"


def test_keeps_an_existing_localhost_range_and_profile() -> None:
    env = {DISCOVERY_RANGE_VAR: "LOCALHOST", PROFILES_FILE_VAR: "/somewhere/else.xml"}
    ensure_localhost_dds(env)
    assert env == {DISCOVERY_RANGE_VAR: "LOCALHOST", PROFILES_FILE_VAR: "/somewhere/else.xml"}


@pytest.mark.parametrize("value", ["SUBNET", "SYSTEM_DEFAULT", "OFF", "localhost", ""])
def test_rejects_any_other_range_without_touching_env(value: str) -> None:
    env = {DISCOVERY_RANGE_VAR: value}
    with pytest.raises(DdsEnvironmentError, match=f"{DISCOVERY_RANGE_VAR}={value!r}.*only runs DDS on localhost"):
        ensure_localhost_dds(env)
    assert env == {DISCOVERY_RANGE_VAR: value}


def test_this_test_process_runs_with_localhost_dds() -> None:
    # conftest.py applies it to os.environ before anything can start a ROS context.
    assert os.environ[DISCOVERY_RANGE_VAR] == "LOCALHOST"
    assert Path(os.environ[PROFILES_FILE_VAR]).is_file()


def test_profile_whitelists_only_loopback_and_disables_builtin_transports() -> None:
    root = ET.parse(fastdds_profile_path()).getroot()
    descriptors = {d.findtext("f:transport_id", namespaces=NS): d
                   for d in root.iterfind(".//f:transport_descriptor", NS)}
    kinds = {tid: d.findtext("f:type", namespaces=NS) for tid, d in descriptors.items()}
    assert sorted(kinds.values()) == ["SHM", "UDPv4"]
    for tid, desc in descriptors.items():
        if kinds[tid] == "UDPv4":
            addresses = [a.text for a in desc.iterfind("f:interfaceWhiteList/f:address", NS)]
            assert addresses == ["127.0.0.1"]
        else:
            assert desc.findtext("f:segment_size", namespaces=NS) == "33554432"
    participants = root.findall("f:participant", NS)
    assert len(participants) == 1 and participants[0].get("is_default_profile") == "true"
    rtps = participants[0].find("f:rtps", NS)
    assert rtps.findtext("f:useBuiltinTransports", namespaces=NS) == "false"
    assert sorted(t.text for t in rtps.iterfind("f:userTransports/f:transport_id", NS)) == sorted(descriptors)


def test_installed_profile_is_the_repository_profile() -> None:
    installed = Path(sys.prefix) / "share" / "qdp_common" / "config" / "fastdds_localhost.xml"
    assert installed.read_bytes() == (REPO / "config" / "fastdds_localhost.xml").read_bytes()


def test_repo_root_and_config_dir() -> None:
    assert paths.repo_root() == REPO
    assert paths.config_dir() == REPO / "config"


def test_config_dir_env_override(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(paths.CONFIG_DIR_ENV, str(tmp_path))
    assert paths.config_dir() == tmp_path
    monkeypatch.setenv(paths.CONFIG_DIR_ENV, str(tmp_path / "missing"))
    with pytest.raises(FileNotFoundError, match="QDP_CONFIG_DIR"):
        paths.config_dir()


def test_config_dir_falls_back_to_installed_share(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(paths.CONFIG_DIR_ENV, raising=False)
    monkeypatch.setattr(paths, "repo_root", lambda start=None: None)
    assert paths.config_dir() == Path(sys.prefix) / "share" / "qdp_common" / "config"


def test_dds_env_console_script_prints_exports() -> None:
    env = {k: v for k, v in os.environ.items() if k not in (DISCOVERY_RANGE_VAR, PROFILES_FILE_VAR)}
    exe = Path(sys.prefix) / "lib" / "qdp_common" / "qdp_dds_env"
    out = subprocess.run([str(exe)], env=env, capture_output=True, text=True, check=True, timeout=60).stdout
    assert f"export {DISCOVERY_RANGE_VAR}=LOCALHOST" in out.splitlines()
    assert f"export {PROFILES_FILE_VAR}={REPO / 'config' / 'fastdds_localhost.xml'}" in out.splitlines()
    # scripts/setup.sh also puts it on the venv's PATH (there is no `ros2 run` here).
    assert (Path(sys.prefix) / "bin" / "qdp_dds_env").resolve() == exe.resolve()


def test_dds_env_console_script_refuses_a_wider_range() -> None:
    env = {**os.environ, DISCOVERY_RANGE_VAR: "SUBNET"}
    exe = Path(sys.prefix) / "bin" / "qdp_dds_env"
    proc = subprocess.run([str(exe)], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and proc.stdout == ""
    assert "qdp_dds_env: error: ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET'" in proc.stderr


def test_each_test_module_runs_on_a_ros_domain_of_its_own(ros_domain: str) -> None:
    from conftest import DOMAIN_OF_MODULE, GIVEN_DOMAIN

    from graph_util import graph_env

    assert graph_env()["ROS_DOMAIN_ID"] == os.environ["ROS_DOMAIN_ID"] == ros_domain, "the nodes' domain is it"
    others = {m: d for m, d in DOMAIN_OF_MODULE.items() if m != __name__}
    if GIVEN_DOMAIN is None:
        assert 20 <= int(ros_domain) < 100
        assert ros_domain not in others.values() or len(others) >= 80, others  # fresh until all 80 are used
    else:
        assert ros_domain == GIVEN_DOMAIN
