"""The hand files of the shipped DH hands, written from their DH descriptions.

``thesis``, ``thesis3`` and ``dlr_hand2`` are described in code as DH chains
(:mod:`ipc_core.model.hand_description`); their hand files and MJCF models under
``ipc_core/hands/`` are this module's output. ``tests/unit/test_hand_file.py`` checks that
the committed files are what it writes, so the generator and the files cannot drift. After
changing a DH description, rewrite them with::

    python -m ipc_core.model.dh_hand_files
"""

from __future__ import annotations

import sys
from pathlib import Path

from .hand_description import DH_GENERATORS, HANDS_DIR, HandDescription
from .mjcf import dh_hand_mjcf
from .objects import ObjectSpec

#: the default object of each shipped DH hand (the thesis's sphere; for the DLR Hand II the
#: thesis's sphere at the hand's scale, diameter 40.5 mm and about 60 g, issue 11)
DH_OBJECTS = {"thesis": ObjectSpec(), "thesis3": ObjectSpec(),
              "dlr_hand2": ObjectSpec("sphere", (0.02025,), 0.06)}


def _num(x: float) -> str:
    return repr(float(x))


def dh_hand_yaml(hand: HandDescription, model: str, obj: ObjectSpec | None) -> str:
    """The hand file of a DH hand whose model file is ``model``."""
    lines = [f"# {hand.name}: written by `python -m ipc_core.model.dh_hand_files` from its DH",
             "# description (ipc_core.model.hand_description); do not edit by hand.",
             f"name: {hand.name}", f"model: {model}", f"palm: {hand.palm}", "fingers:"]
    for f in hand.fingers:
        lines += [f"  - name: {f.name}",
                  f"    joints: [{', '.join(f.joint_names)}]",
                  f"    tip: {{site: {f.tip_site}, radius: {_num(f.tip_radius)}}}"]
    names = [f.name for f in hand.fingers]
    (a, b), (c, d) = hand.frame_pairs
    lines.append(f"frame_pairs: [[{names[a]}, {names[b]}], [{names[c]}, {names[d]}]]")
    limits = hand.effort_limit_array
    if (limits == limits[0]).all():
        lines.append(f"effort_limits: {_num(limits[0])}")
    else:
        lines.append("effort_limits: {" + ", ".join(
            f"{j}: {_num(v)}" for j, v in zip(hand.joint_names, limits, strict=True)) + "}")
    if hand.couplings:
        lines.append("couplings:")
        lines += [f"  - {{joint: {c.joint}, follows: {c.follows}, ratio: {_num(c.ratio)}"
                  + (", mechanical: true}" if c.mechanical else "}") for c in hand.couplings]
    if obj is not None:
        size = ", ".join(_num(s) for s in obj.size)
        lines.append(f"object: {{shape: {obj.shape}, size: [{size}], mass: {_num(obj.mass)}, "
                     f"friction: {_num(obj.friction)}}}")
    lines.append(f"units: {{length: {_num(hand.length_unit)}, name: {hand.length_unit_name}}}")
    return "\n".join(lines) + "\n"


def dh_hand_files(name: str) -> dict[str, str]:
    """{file name: text} of the shipped DH hand ``name`` (its hand file and model)."""
    hand = DH_GENERATORS[name]()
    return {f"{name}.yaml": dh_hand_yaml(hand, f"{name}.xml", DH_OBJECTS.get(name)),
            f"{name}.xml": dh_hand_mjcf(hand)}


def write_dh_hand_files(root: Path = HANDS_DIR) -> list[Path]:
    """Write every shipped DH hand's files under ``root``; returns the paths."""
    written = []
    for name in DH_GENERATORS:
        folder = root / name
        folder.mkdir(parents=True, exist_ok=True)
        for file, text in dh_hand_files(name).items():
            (folder / file).write_text(text)
            written.append(folder / file)
    return written


def main() -> int:
    for path in write_dh_hand_files():
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
