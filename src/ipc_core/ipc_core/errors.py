"""Exceptions of the core library.

Every input check in the core raises a subclass of :class:`IpcError`, so callers (the ROS
nodes in particular) can catch one base class and report the message, which always names the
offending field and the valid range.
"""

from __future__ import annotations


class IpcError(Exception):
    """Base class of all errors raised by the core library."""


class ConfigError(IpcError, ValueError):
    """A configuration value is invalid; the message names the field and the valid range."""


class ModelError(IpcError):
    """A model (hand, object or grasp) cannot be built or evaluated."""
