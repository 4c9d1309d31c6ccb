"""Typed specs for every kind of component the suite composes.

A plugin registers components by handing one of these dataclasses to the ``register``
callback of a hook (see :mod:`rxr_bench.hookspecs`). A spec is pure data: its ``factory``
is either a callable or a lazy ``"module:attribute"`` reference, so that listing plugins
never imports a physics engine. ``factory=None`` marks a component whose name is part of
the benchmark but whose implementation has not landed yet; asking for it fails clearly.

Every spec carries a ``version``: a component that changes what it computes bumps its
version, so results produced by old and new definitions never mix in one table.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from rxr_bench.errors import NotBuiltError, PluginError, UsageError

NAME_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
OPTION_TYPES = (bool, int, float, str)


@dataclass(frozen=True)
class Option:
    """One tunable option of a component, with its default and the reason for it."""

    name: str
    type: type
    default: Any
    help: str
    choices: tuple[Any, ...] | None = None

    def __post_init__(self) -> None:
        if not NAME_PATTERN.match(self.name):
            raise PluginError(f"option name {self.name!r} must match {NAME_PATTERN.pattern}")
        if self.type not in OPTION_TYPES:
            valid = ", ".join(t.__name__ for t in OPTION_TYPES)
            raise PluginError(f"option {self.name!r} has type {self.type!r}; valid: {valid}")
        if self.choices is not None and self.default not in self.choices:
            raise PluginError(
                f"option {self.name!r}: default {self.default!r} not in {self.choices}"
            )

    def parse(self, text: str) -> Any:
        """Parse a command-line string into this option's type, or raise ValueError."""
        if self.type is bool:
            lowered = text.strip().lower()
            if lowered in ("1", "true", "yes", "on"):
                value: Any = True
            elif lowered in ("0", "false", "no", "off"):
                value = False
            else:
                raise ValueError(f"option {self.name!r} expects true/false, got {text!r}")
        else:
            try:
                value = self.type(text)
            except ValueError:
                raise ValueError(
                    f"option {self.name!r} expects {self.type.__name__}, got {text!r}"
                ) from None
        if self.choices is not None and value not in self.choices:
            valid = ", ".join(str(c) for c in self.choices)
            raise ValueError(f"option {self.name!r} got {value!r}; valid: {valid}")
        return value


@dataclass(frozen=True, kw_only=True)
class ComponentSpec:
    """Fields common to every component kind."""

    kind: ClassVar[str] = "component"
    name: str
    description: str
    factory: Callable[..., Any] | str | None
    options: tuple[Option, ...] = ()
    version: str = "1"
    requires: tuple[str, ...] = ()
    """Top-level modules of optional packages the factory imports (e.g. ``warp``), which
    only an extra of the plugin's distribution installs."""
    extra: str = ""
    """The pip requirement that installs ``requires`` (e.g. ``rxr-bench[gpu]``)."""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not NAME_PATTERN.match(self.name):
            raise PluginError(f"{self.kind} name {self.name!r} must match {NAME_PATTERN.pattern}")
        if not self.description or "\n" in self.description:
            raise PluginError(f"{self.kind} {self.name!r} needs a one-line description")
        if isinstance(self.factory, str) and ":" not in self.factory:
            raise PluginError(
                f"{self.kind} {self.name!r}: lazy factory {self.factory!r} "
                "must be 'module:attribute'"
            )
        names = [o.name for o in self.options]
        if len(names) != len(set(names)):
            raise PluginError(f"{self.kind} {self.name!r} declares an option twice: {names}")

    @property
    def built(self) -> bool:
        """True when the component has an implementation that can be constructed."""
        return self.factory is not None

    def load_factory(self) -> Callable[..., Any]:
        """Return the factory, importing a lazy ``module:attribute`` reference on first use."""
        if self.factory is None:
            raise NotBuiltError(f"{self.kind} '{self.name}' is registered but not built yet")
        if callable(self.factory):
            return self.factory
        return self._load(self.factory, "factory")

    def missing(self) -> list[str]:
        """The modules of ``requires`` that are not installed."""
        return [name for name in self.requires if importlib.util.find_spec(name) is None]

    def _load(self, reference: str, what: str) -> Callable[..., Any]:
        """Import a lazy ``module:attribute`` reference of this component; a missing
        optional package is a usage error that says what to install."""
        module_name, _, attribute = reference.partition(":")
        missing = self.missing()
        if missing:
            install = f": pip install '{self.extra}'" if self.extra else ""
            raise UsageError(
                f"{self.kind} '{self.name}' needs {', '.join(missing)}, not installed{install}"
            )
        module = importlib.import_module(module_name)
        try:
            target = module
            for part in attribute.split("."):
                target = getattr(target, part)
        except AttributeError:
            raise PluginError(
                f"{self.kind} '{self.name}': {what} {reference!r} does not exist"
            ) from None
        return target  # type: ignore[return-value]

    def option(self, name: str) -> Option:
        for opt in self.options:
            if opt.name == name:
                return opt
        valid = ", ".join(o.name for o in self.options) or "(none)"
        raise KeyError(f"{self.kind} '{self.name}' has no option {name!r}; valid: {valid}")

    def require_options(self, names: Iterable[str]) -> None:
        """A :class:`UsageError` naming the first of ``names`` this component lacks."""
        for name in names:
            try:
                self.option(name)
            except KeyError as exc:
                raise UsageError(str(exc).strip("'\"")) from None

    def defaults(self) -> dict[str, Any]:
        return {o.name: o.default for o in self.options}


@dataclass(frozen=True, kw_only=True)
class SimulatorSpec(ComponentSpec):
    """A physics backend. The factory builds a simulator for an object and hand."""

    kind: ClassVar[str] = "simulator"


@dataclass(frozen=True, kw_only=True)
class ResetSourceSpec(ComponentSpec):
    """Where episodes start (tree states, sampled grasps, visited states, a fixed state)."""

    kind: ClassVar[str] = "reset source"
    tasks: tuple[str, ...] = ()
    """Tasks the source can serve; empty means every task."""


@dataclass(frozen=True, kw_only=True)
class PretrainingSpec(ComponentSpec):
    """A warm start for the learner, run before RL (e.g. imitation pre-training)."""

    kind: ClassVar[str] = "pretraining scheme"
    needs_tree: bool = False
    """True when the scheme learns from R×R tree paths, so a tree must be grown first."""


@dataclass(frozen=True, kw_only=True)
class HardwareTargetSpec(ComponentSpec):
    """Where a trained policy is finally evaluated: a real hand or a simulated stand-in."""

    kind: ClassVar[str] = "hardware target"
    setup: str = ""
    """``module:attribute`` of the target's set-up commands, ``main(argv, prog) -> exit
    code``, run by ``rxr-bench hardware --target NAME ...`` (empty: none)."""

    def load_setup(self) -> Callable[[list[str], str], int]:
        """The set-up commands, imported on first use like the factory."""
        return self._load(self.setup, "setup")


@dataclass(frozen=True, kw_only=True)
class TaskSpec(ComponentSpec):
    """A manipulation task (reward, observation, termination)."""

    kind: ClassVar[str] = "task"
    goal_conditioned: bool = False
    """True when the task has a success criterion (g2r, reorient)."""


OBJECT_CATEGORIES = ("easy", "medium", "hard")


@dataclass(frozen=True, kw_only=True)
class ObjectSpec(ComponentSpec):
    """A manipulated object. The factory returns its engine-independent geometry."""

    kind: ClassVar[str] = "object"
    category: str

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.category not in OBJECT_CATEGORIES:
            valid = ", ".join(OBJECT_CATEGORIES)
            raise PluginError(
                f"object {self.name!r} has category {self.category!r}; valid: {valid}"
            )


@dataclass(frozen=True, kw_only=True)
class MethodSpec(ComponentSpec):
    """A named combination of a reset source and an optional pretraining scheme, or a
    reference policy that learns nothing (``hold``, ``random``:
    :mod:`rxr_bench.evaluation.reference`).

    A method is pure composition, so its factory may be ``None`` and it is still runnable
    once the components it names are built.
    """

    kind: ClassVar[str] = "method"
    factory: Callable[..., Any] | str | None = None
    reset_source: str | None = None
    pretraining: str | None = None
    reset_source_options: dict[str, Any] = field(default_factory=dict)
    reference_policy: str | None = None
    """A reference policy evaluated instead of training (no reset source, no pretraining)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.reference_policy is None and self.reset_source is None:
            raise PluginError(f"method {self.name!r} needs a reset source (or a reference policy)")
        if self.reference_policy is not None and (self.reset_source or self.pretraining):
            raise PluginError(
                f"method {self.name!r}: a reference policy trains nothing, so it takes no "
                "reset source or pretraining"
            )

    @property
    def built(self) -> bool:
        return True


@dataclass(frozen=True, kw_only=True)
class ProtocolSpec(ComponentSpec):
    """A standardised evaluation protocol (returns, success rate, revolutions)."""

    kind: ClassVar[str] = "evaluation protocol"
    tasks: tuple[str, ...] = ()
    """Tasks the protocol applies to; empty means every task."""


SPEC_TYPES: dict[str, type[ComponentSpec]] = {
    "simulator": SimulatorSpec,
    "reset_source": ResetSourceSpec,
    "pretraining": PretrainingSpec,
    "hardware_target": HardwareTargetSpec,
    "task": TaskSpec,
    "object": ObjectSpec,
    "method": MethodSpec,
    "protocol": ProtocolSpec,
}
"""Kind key (as used in the registry and in JSON) -> spec class."""
