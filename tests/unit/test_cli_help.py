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



_PARSE = argparse.ArgumentParser.parse_args  # the real one (the tests above intercept it)


def _required(script: str) -> list[str]:
    return ["--out", "x"] if script == "reproduce_thesis.py" else []


@pytest.mark.parametrize("script", SCRIPTS)
def test_hand_and_object_options(script: str, monkeypatch: pytest.MonkeyPatch,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    """Every script takes --hand (validated by hand_by_name, the string passed on) and
    --object (sphere:D:M | cylinder:D:H:M | box:X:Y:Z:M); a bad value is refused while
    parsing, with the reason naming the field."""
    from ipc_core.model.objects import ObjectSpec

    parser = _parser(script, monkeypatch)
    dests = {a.dest: a for a in parser._actions}
    assert "hand" in dests and "object" in dests, script
    for shape in ("sphere:D:M", "cylinder:D:H:M", "box:X:Y:Z:M"):
        assert shape in dests["object"].help, f"{script} --object: help omits {shape}"
    base = _required(script)
    args = _PARSE(parser, [*base, "--hand", "thesis", "--object", "cylinder:0.5:0.6:0.7"])
    assert args.hand == "thesis"
    got = args.object if isinstance(args.object, ObjectSpec) else None
    if got is None:  # launch.py passes the text on to the nodes' parameters
        assert args.object == "cylinder:0.5:0.6:0.7"
    else:
        assert got == ObjectSpec("cylinder", (0.25, 0.3), 0.7)
    assert _PARSE(parser, base).object is None  # none given: the default object
    for bad, words in ((["--object", "sphere:x:0.8"], ("--object", "field D")),
                       (["--object", "cube:1:1"], ("--object", "shape")),
                       (["--hand", "no_such_hand"], ("--hand", "no_such_hand"))):
        with pytest.raises(SystemExit) as exc:
            _PARSE(parser, [*base, *bad])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        for w in words:
            assert w in err, (script, bad, err)
