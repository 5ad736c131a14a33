"""``scripts/bench.py --hand/--object`` reach the graph benchmarks: the options of the graph
runs of ipc_bringup.lockstep_bench and ipc_bringup.realtime_bench carry the hand and the
object (run_graph is intercepted, so nothing runs), and the thesis hand with its default
object stays their default."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]


class _Captured(Exception):
    """Raised instead of running the graph: carries its options."""

    def __init__(self, opts: Any) -> None:
        super().__init__("captured")
        self.opts = opts


def _capture(opts: Any, *_a: Any, **_k: Any) -> Any:
    raise _Captured(opts)


@pytest.fixture()
def bench() -> Any:
    path = REPO / "scripts" / "bench.py"
    spec = importlib.util.spec_from_file_location("_script_bench", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_lockstep_bench_runs_the_hand_and_object_given(monkeypatch: pytest.MonkeyPatch) -> None:
    lockstep_bench = pytest.importorskip("ipc_bringup.lockstep_bench")
    monkeypatch.setattr(lockstep_bench, "run_graph", _capture)
    with pytest.raises(_Captured) as got:
        lockstep_bench.benchmark_lockstep(0.1, hand="dlr_hand2", obj="sphere:0.05:0.1")
    assert (got.value.opts.hand, got.value.opts.object) == ("dlr_hand2", "sphere:0.05:0.1")
    with pytest.raises(_Captured) as got:
        lockstep_bench.benchmark_lockstep(0.1)
    assert (got.value.opts.hand, got.value.opts.object) == ("thesis", None)


def test_realtime_bench_runs_the_hand_and_object_given(monkeypatch: pytest.MonkeyPatch) -> None:
    realtime_bench = pytest.importorskip("ipc_bringup.realtime_bench")
    monkeypatch.setattr(realtime_bench, "run_graph", _capture)
    with pytest.raises(_Captured) as got:
        realtime_bench.benchmark_realtime(0.1, hand="dlr_hand2", obj="box:0.01:0.02:0.03:0.1")
    assert (got.value.opts.hand, got.value.opts.object) == ("dlr_hand2",
                                                             "box:0.01:0.02:0.03:0.1")
    with pytest.raises(_Captured) as got:
        realtime_bench.benchmark_realtime(0.1)
    assert (got.value.opts.hand, got.value.opts.object) == ("thesis", None)


def test_bench_passes_its_options_to_the_graph_benchmarks(
        bench: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    realtime_bench = pytest.importorskip("ipc_bringup.realtime_bench")
    calls: list[dict[str, Any]] = []

    def lockstep(duration: float, **kw: Any) -> dict[str, Any]:
        calls.append({"duration": duration, **kw})
        return {"lockstep_rtf": 1.0, "lockstep_rate_hz": 2.0}

    monkeypatch.setattr(bench, "_find_lockstep", lambda: (lockstep, "fake"))
    out = bench.bench_graph(0.5, "dlr_hand2", "sphere:0.05:0.1")
    assert out["lockstep_rtf"] == 1.0
    assert calls == [{"duration": 0.5, "hand": "dlr_hand2", "obj": "sphere:0.05:0.1"}]

    def realtime(*_a: Any, **kw: Any) -> dict[str, Any]:
        calls.append(kw)
        return {}

    monkeypatch.setattr(realtime_bench, "benchmark_realtime", realtime)
    from ipc_core.io.cli_specs import object_arg

    args = argparse.Namespace(realtime_duration=1.0, state_rate=0.0, no_busy_core=True,
                              rt_priority=0, hand="dlr_hand2",
                              object=object_arg("cylinder:0.04:0.05:0.1"))
    bench.bench_realtime(args)
    assert (calls[-1]["hand"], calls[-1]["obj"]) == ("dlr_hand2", "cylinder:0.04:0.05:0.1")
    args.object = None
    bench.bench_realtime(args)
    assert calls[-1]["obj"] is None
