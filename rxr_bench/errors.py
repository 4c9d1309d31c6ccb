"""Exceptions the CLI turns into one-line messages with a fixed exit code."""

from __future__ import annotations


class RxrBenchError(Exception):
    """Base class: a failure with a message fit for a user, no traceback needed."""

    exit_code = 1


class UsageError(RxrBenchError):
    """The user asked for something invalid (unknown name, bad option value)."""

    exit_code = 2


class UnknownComponentError(UsageError, KeyError):
    """A component name that no plugin registered."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class PolicyError(RxrBenchError):
    """A policy produced actions no environment can take (NaN or infinite): whatever ran it
    (an evaluation, a training step) failed; not a usage error."""


class DivergenceError(RxrBenchError):
    """A simulation diverged (non-finite state) where the caller required it not to."""


class PluginError(RxrBenchError):
    """A plugin is broken: bad spec, failed import, raised in a hook, or a name clash."""


class DuplicateComponentError(PluginError):
    """Two plugins registered the same name for the same kind of component."""


class NotBuiltError(RxrBenchError):
    """A benchmark component that is named and registered but not implemented yet."""

    exit_code = 3


class HardwareError(RxrBenchError):
    """A hand stopped for a safety reason (lost or corrupt reply, a port that will not open);
    its torque is off by the time this reaches the user."""
