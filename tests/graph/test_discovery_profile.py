"""The launcher's Fast DDS discovery profile (ipc_bringup/config/fastdds_discovery.xml):
set for the node processes and the launcher's participant unless the user set one, and a
well-formed default participant profile with the announcement periods docs/interfaces.md
states."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from ipc_bringup.graph import _PARTICIPANT_VARS, DDS_PROFILES_VAR, discovery_profile, graph_env

NS = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def _seconds(el: ET.Element) -> float:
    sec = el.find("d:sec", NS)
    nsec = el.find("d:nanosec", NS)
    return (0.0 if sec is None else float(sec.text or 0)) + (
        0.0 if nsec is None else float(nsec.text or 0) * 1e-9)


def test_graph_env_sets_the_profile_unless_one_is_set() -> None:
    path = discovery_profile()
    assert path is not None and Path(path).is_file()
    assert graph_env({})[DDS_PROFILES_VAR] == path
    assert graph_env({DDS_PROFILES_VAR: "/mine.xml"})[DDS_PROFILES_VAR] == "/mine.xml"
    assert DDS_PROFILES_VAR in _PARTICIPANT_VARS  # the launcher's own participant too


def test_the_profile_is_the_default_participant_profile_with_fast_announcements() -> None:
    path = discovery_profile()
    assert path is not None
    root = ET.parse(path).getroot()
    (part,) = root.findall("d:profiles/d:participant", NS)
    assert part.get("is_default_profile") == "true"
    disc = part.find("d:rtps/d:builtin/d:discovery_config", NS)
    assert disc is not None
    initial = disc.find("d:initialAnnouncements", NS)
    assert initial is not None
    assert int(initial.findtext("d:count", namespaces=NS) or 0) == 10
    period = initial.find("d:period", NS)
    lease = disc.find("d:leaseAnnouncement", NS)
    assert period is not None and lease is not None
    assert _seconds(period) == 0.05
    assert _seconds(lease) == 0.25
