"""Every option of the scripts has help text, and options taking names list the valid ones.

The parsers are taken from the scripts' own ``main`` (``ArgumentParser.parse_args`` is
intercepted, so nothing runs), and their name lists are checked against the libraries'
lists (one list per idea: scenarios, hands, controller modes, backends).
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
from typing import Any

import pytest

from ipc_core.control.controller_config import MODES
from ipc_core.io.cli_specs import hand_arg
from ipc_core.loop.runner import BACKENDS
from ipc_core.loop.scenario import builtin_scenarios
from ipc_core.model.hand_description import hand_names

REPO = Path(__file__).resolve().parents[2]
SCRIPTS = ("demo.py", "reproduce_thesis.py", "bench.py", "launch.py")
NAME_LISTS = {"mode": set(MODES), "scenario": set(builtin_scenarios()),
              "backend": set(BACKENDS)}


class _Parsed(Exception):
    """Raised instead of parsing: carries the parser."""


def _parser(script: str, monkeypatch: pytest.MonkeyPatch) -> argparse.ArgumentParser:
    path = REPO / "scripts" / script
    spec = importlib.util.spec_from_file_location(f"_script_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)

    def capture(self: argparse.ArgumentParser, *_a: Any, **_k: Any) -> None:
        raise _Parsed(self)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", capture)
    with pytest.raises(_Parsed) as caught:
        module.main([])
    return caught.value.args[0]


@pytest.mark.parametrize("script", SCRIPTS)
def test_every_option_has_help_listing_its_names(script: str,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    parser = _parser(script, monkeypatch)
    options = [a for a in parser._actions if not isinstance(a, argparse._HelpAction)]
    assert options
    for action in options:
        flag = "/".join(action.option_strings) or action.dest
        assert action.help and action.help != argparse.SUPPRESS, f"{script} {flag}: no help"
        for choice in action.choices or ():
            assert str(choice) in action.help, f"{script} {flag}: help omits {choice!r}"
        if action.dest in NAME_LISTS:
            assert set(action.choices or ()) == NAME_LISTS[action.dest], \
                f"{script} {flag}: not the library's list of names"
        if action.dest == "hand":  # validated by hand_by_name (a name or what else it takes)
            assert action.choices is None and action.type is hand_arg, f"{script} {flag}"
            for name in hand_names():
                assert name in action.help, f"{script} {flag}: help omits {name!r}"

