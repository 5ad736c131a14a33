"""The shipped diagnostic_aggregator analyzers match the status every node publishes.

The analyzer file is ``ipc_bringup/config/diagnostic_analyzers.yaml`` (installed to
``share/ipc_bringup/config``). A node's status is named after the node
(``ipc_ros_common.node_runtime.diagnostic_name``: its fully qualified name without the
leading slash), so the names are read from the node sources' ``super().__init__("...")``,
and matched the way diagnostic_aggregator's GenericAnalyzer matches (regex, expected, name,
startswith, contains), at the root and under a namespace.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
ANALYZERS = REPO / "ipc_bringup" / "config" / "diagnostic_analyzers.yaml"
MATCH_KEYS = ("regex", "expected", "name", "startswith", "contains")


def _node_names() -> list[str]:
    names = []
    for src in sorted(REPO.glob("*_pkg/*_pkg/*_node.py")):
        found = re.findall(r'super\(\)\.__init__\(\s*"(\w+)"', src.read_text())
        assert len(found) == 1, f"{src}: one node name expected, found {found}"
        names += found
    return names


def _generic_analyzers(tree: dict[str, Any], path: str = "") -> dict[str, dict[str, Any]]:
    """Every GenericAnalyzer of an analyzer tree (AnalyzerGroups descended), by full path."""
    out: dict[str, dict[str, Any]] = {}
    for key, spec in tree.items():
        if not isinstance(spec, dict) or "type" not in spec:
            continue
        full = f"{path}/{spec.get('path', key)}"
        if spec["type"] == "diagnostic_aggregator/AnalyzerGroup":
            out.update(_generic_analyzers(spec.get("analyzers", {}), full))
        else:
            out[full] = spec
    return out


def _as_list(value: Any) -> list[str]:
    return [value] if isinstance(value, str) else list(value or [])


def _matches(spec: dict[str, Any], status_name: str) -> bool:
    """GenericAnalyzer::match (diagnostic_aggregator/src/generic_analyzer.cpp)."""
    return (any(re.fullmatch(r, status_name) for r in _as_list(spec.get("regex")))
            or status_name in _as_list(spec.get("expected"))
            or status_name in _as_list(spec.get("name"))
            or any(status_name.startswith(s) for s in _as_list(spec.get("startswith")))
            or any(c in status_name for c in _as_list(spec.get("contains"))))


@pytest.fixture(scope="module")
def analyzers() -> dict[str, dict[str, Any]]:
    doc = yaml.safe_load(ANALYZERS.read_text())
    params = doc["analyzers"]["ros__parameters"]
    assert params.get("path"), "the aggregator's base path"
    found = _generic_analyzers(params, f"/{params['path']}")
    assert found, "no GenericAnalyzer in the file"
    return found


def test_every_analyzer_is_loadable(analyzers: dict[str, dict[str, Any]]) -> None:
    """What GenericAnalyzer::init refuses: no path, or no way of matching a status."""
    for full, spec in analyzers.items():
        assert spec["type"] == "diagnostic_aggregator/GenericAnalyzer", full
        assert isinstance(spec.get("path"), str) and spec["path"], full
        assert any(_as_list(spec.get(k)) for k in MATCH_KEYS), f"{full}: matches nothing"


def test_the_node_names_are_read() -> None:
    assert sorted(_node_names()) == ["disturbance", "hand_sim", "ipc_controller",
                                     "surface_normals"]


@pytest.mark.parametrize("namespace", ["", "left/"])
def test_every_node_status_is_matched_by_exactly_one_analyzer(
        analyzers: dict[str, dict[str, Any]], namespace: str) -> None:
    for node in _node_names():
        status = namespace + node
        hits = [full for full, spec in analyzers.items() if _matches(spec, status)]
        assert len(hits) == 1, f"status {status!r} is matched by {hits} (one expected)"
        assert node in hits[0], f"{status!r} lands under {hits[0]!r}"

