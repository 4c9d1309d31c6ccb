"""Discovering plugins through the ``rxr_bench`` entry-point group and building the registry.

Built-in components load exactly like a third party's: ``rxr-bench``'s own pyproject declares
entry points in the same group. Each entry point is imported and each of its hooks is called on
its own, so one broken plugin is reported once on stderr and every other plugin still works.
``RXR_BENCH_STRICT_PLUGINS=1`` turns a broken plugin into a hard error.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable
from importlib.metadata import EntryPoint, entry_points
from types import ModuleType
from typing import IO, Any

import pluggy

from rxr_bench import hookspecs
from rxr_bench.errors import PluginError
from rxr_bench.registry import PluginOrigin, PluginStatus, Registry, suggest
from rxr_bench.specs import SPEC_TYPES, ComponentSpec

ENTRY_POINT_GROUP = hookspecs.PROJECT_NAME
STRICT_ENV = "RXR_BENCH_STRICT_PLUGINS"

_registry: Registry | None = None


def strict_from_env() -> bool:
    return os.environ.get(STRICT_ENV, "").strip().lower() in ("1", "true", "yes", "on")


def origin_of(entry_point: EntryPoint) -> PluginOrigin:
    dist = entry_point.dist
    distribution = dist.metadata["Name"] if dist is not None else "(unknown distribution)"
    version = dist.version if dist is not None else "?"
    return PluginOrigin(
        distribution=distribution,
        version=version,
        module=entry_point.value,
        entry_point=entry_point.name,
    )


def describe_exception(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _check_hook_names(module: ModuleType) -> None:
    """Reject ``register_*`` hook implementations that match no hook spec (typos)."""
    for attribute in dir(module):
        function = getattr(module, attribute)
        if not callable(function) or not hasattr(function, f"{ENTRY_POINT_GROUP}_impl"):
            continue
        if attribute not in hookspecs.HOOK_KINDS:
            close = suggest(attribute, list(hookspecs.HOOK_KINDS))
            hint = f"; did you mean {close!r}?" if close else ""
            raise PluginError(f"unknown hook {attribute!r}{hint}")


class _Loader:
    """Imports entry points and collects their registrations, isolating failures."""

    def __init__(self) -> None:
        self.manager = pluggy.PluginManager(hookspecs.PROJECT_NAME)
        self.manager.add_hookspecs(hookspecs)
        self.origins: dict[str, PluginOrigin] = {}
        self.failures: dict[str, str] = {}
        self.staged: dict[str, list[ComponentSpec]] = {}

    def import_plugin(self, key: str, origin: PluginOrigin, load: Callable[[], Any]) -> None:
        self.origins[key] = origin
        try:
            module = load()
            _check_hook_names(module)
            self.manager.register(module, name=key)
        except Exception as exc:  # a plugin may fail in any way; report it, keep going
            self.failures[key] = f"failed to import: {describe_exception(exc)}"
            return
        self.staged[key] = []

    def call_hooks(self) -> None:
        for hook_name, kind in hookspecs.HOOK_KINDS.items():
            caller = getattr(self.manager.hook, hook_name)
            for impl in caller.get_hookimpls():
                key = impl.plugin_name
                if key in self.failures:
                    continue
                register = self._register_callback(key, hook_name, SPEC_TYPES[kind])
                try:
                    impl.function(**{arg: register for arg in impl.argnames})
                except Exception as exc:
                    self.failures[key] = f"raised in {hook_name}: {describe_exception(exc)}"

    def _register_callback(
        self, key: str, hook_name: str, spec_type: type[ComponentSpec]
    ) -> Callable[[ComponentSpec], None]:
        def register(spec: ComponentSpec) -> None:
            if not isinstance(spec, spec_type):
                raise PluginError(
                    f"{hook_name} got {type(spec).__name__}; expected {spec_type.__name__}"
                )
            self.staged[key].append(spec)

        return register

    def build(self, registry: Registry) -> None:
        for key, origin in self.origins.items():
            if key in self.failures:
                registry.plugins.append(PluginStatus(origin, "failed", self.failures[key]))
                continue
            for spec in self.staged[key]:
                registry.add(spec, origin)
            registry.plugins.append(PluginStatus(origin, "loaded"))


def build_registry(
    entry_points_: Iterable[EntryPoint] | None = None,
    *,
    modules: Iterable[tuple[PluginOrigin, ModuleType]] = (),
    strict: bool | None = None,
    stderr: IO[str] | None = None,
) -> Registry:
    """Load plugins and return a fresh registry.

    ``entry_points_`` defaults to every entry point in the ``rxr_bench`` group; ``modules``
    adds already-imported plugin modules (for tests and embedding).
    """
    if entry_points_ is None:
        entry_points_ = entry_points(group=ENTRY_POINT_GROUP)
    if strict is None:
        strict = strict_from_env()
    loader = _Loader()
    ordered = sorted(entry_points_, key=lambda ep: (origin_of(ep).distribution, ep.name))
    for ep in ordered:
        origin = origin_of(ep)
        loader.import_plugin(f"{origin.distribution}:{ep.name}", origin, ep.load)
    for origin, module in modules:
        loader.import_plugin(
            f"{origin.distribution}:{origin.entry_point}", origin, lambda m=module: m
        )
    loader.call_hooks()
    registry = Registry()
    loader.build(registry)
    for status in registry.failed_plugins():
        message = (
            f"plugin {status.origin.distribution} {status.origin.version} "
            f"(entry point {status.origin.entry_point!r} -> {status.origin.module}) {status.error}"
        )
        if strict:
            raise PluginError(f"{message} [{STRICT_ENV}=1]")
        print(
            f"rxr-bench: warning: {message}; its components are unavailable "
            f"(set {STRICT_ENV}=1 to make this an error)",
            file=stderr if stderr is not None else sys.stderr,
        )
    return registry


def get_registry() -> Registry:
    """The process-wide registry, built on first use (so failures are reported once)."""
    global _registry
    if _registry is None:
        _registry = build_registry()
    return _registry


def reset_registry() -> None:
    """Forget the process-wide registry (tests; after installing a plugin at run time)."""
    global _registry
    _registry = None
