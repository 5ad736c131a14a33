"""Command-line specifications of a grasped object: ``sphere:D:M``, ``cylinder:D:H:M``,
``box:X:Y:Z:M``.

The dimensions are the object's full extents (diameter, height, box edges) in the hand
model's length unit (metres for an SI hand, thesis units for the thesis hand), the mass
in kg; :class:`~ipc_core.model.objects.ObjectSpec` stores half sizes (radius, half height,
half edges), so the parser halves them. A bad specification raises
:class:`~ipc_core.errors.ConfigError` naming the field (``D``, ``H``, ``X``, ``M`` ...),
its value and the rule.
"""

from __future__ import annotations

import argparse
import math

from ..errors import ConfigError, IpcError
from ..model.objects import SHAPES, ObjectSpec

__all__ = ["OBJECT_FIELDS", "OBJECT_SPEC_HELP", "parse_object_spec", "object_spec_text",
           "object_dimensions", "object_arg", "hand_arg", "hand_help"]

#: shape -> (field, meaning) of its specification after the shape, mass last
OBJECT_FIELDS: dict[str, tuple[tuple[str, str], ...]] = {
    "sphere": (("D", "diameter"), ("M", "mass [kg]")),
    "cylinder": (("D", "diameter"), ("H", "height (along the object z)"), ("M", "mass [kg]")),
    "box": (("X", "edge along x"), ("Y", "edge along y"), ("Z", "edge along z"),
            ("M", "mass [kg]")),
}

OBJECT_SPEC_HELP = ("the grasped object: sphere:D:M, cylinder:D:H:M or box:X:Y:Z:M (full "
                    "extents in the hand model's length unit, mass in kg; without it, the "
                    "default object)")


def _form(shape: str) -> str:
    return ":".join([shape, *(f for f, _ in OBJECT_FIELDS[shape])])


def parse_object_spec(text: str, friction: float = 1.0) -> ObjectSpec:
    """The :class:`ObjectSpec` of ``text`` (``sphere:D:M`` | ``cylinder:D:H:M`` |
    ``box:X:Y:Z:M``).

    Raises:
        ConfigError: unknown shape, wrong number of fields, or a field that is not a finite
            number > 0; the message names the field.
    """
    owner = f"--object {text!r}"
    parts = [p.strip() for p in str(text).split(":")]
    shape = parts[0].lower()
    if shape not in OBJECT_FIELDS:
        raise ConfigError(f"{owner}: shape = {parts[0]!r}: must be one of "
                          f"{', '.join(_form(s) for s in SHAPES)}")
    fields = OBJECT_FIELDS[shape]
    if len(parts) - 1 != len(fields):
        raise ConfigError(f"{owner}: {len(parts) - 1} value(s) after {shape!r}: must be "
                          f"{len(fields)}, as in {_form(shape)}")
    values: list[float] = []
    for (name, meaning), raw in zip(fields, parts[1:], strict=True):
        try:
            v = float(raw)
        except ValueError:
            raise ConfigError(f"{owner}: field {name} ({meaning}) = {raw!r}: must be a "
                              f"number") from None
        if not (math.isfinite(v) and v > 0.0):
            raise ConfigError(f"{owner}: field {name} ({meaning}) = {raw!r}: must be a "
                              f"finite number > 0")
        values.append(v)
    *dims, mass = values
    return ObjectSpec(shape, tuple(0.5 * d for d in dims), mass, friction)


def object_dimensions(obj: ObjectSpec) -> tuple[float, ...]:
    """The full extents of ``obj`` as :func:`parse_object_spec` takes them (D; D, H;
    X, Y, Z)."""
    return tuple(2.0 * s for s in obj.size)


def object_spec_text(obj: ObjectSpec) -> str:
    """``obj`` as its specification (the inverse of :func:`parse_object_spec`, friction
    aside)."""
    return ":".join([obj.shape, *(f"{v:.12g}" for v in (*object_dimensions(obj), obj.mass))])


# -- argparse types: the scripts' --object and --hand, validated while parsing ----------------
def object_arg(text: str) -> ObjectSpec:
    """``type=`` of a ``--object`` option: the parsed :class:`ObjectSpec` (argparse shows
    the message of a bad one, naming the field)."""
    try:
        return parse_object_spec(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def hand_arg(text: str) -> str:
    """``type=`` of a ``--hand`` option: ``text`` unchanged, once
    :func:`~ipc_core.model.hand_description.hand_by_name` accepts it (its message
    otherwise). The string is what the scripts pass on (to the nodes' ``hand`` parameter)."""
    from ..model.hand_description import hand_by_name

    try:
        hand_by_name(text)
    except (IpcError, OSError, ValueError) as exc:  # a hand file may fail to load, too
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def hand_help(default: str = "thesis") -> str:
    """The help text of a ``--hand`` option (the shipped hands' names)."""
    from ..model.hand_description import hand_names

    return (f"hand model: one of {', '.join(hand_names())}, or anything else "
            f"ipc_core.model.hand_description.hand_by_name accepts (default {default})")
