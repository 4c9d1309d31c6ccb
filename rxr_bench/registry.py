"""The registry: every component the loaded plugins registered, looked up by kind and name."""

from __future__ import annotations

import difflib
from collections.abc import Iterator
from dataclasses import dataclass

from rxr_bench.errors import DuplicateComponentError, UnknownComponentError
from rxr_bench.specs import SPEC_TYPES, ComponentSpec


@dataclass(frozen=True)
class PluginOrigin:
    """Which installed distribution and module a component came from."""

    distribution: str
    version: str
    module: str
    entry_point: str

    def label(self) -> str:
        return f"{self.distribution} {self.version} ({self.module})"

    def as_dict(self) -> dict[str, str]:
        return {
            "distribution": self.distribution,
            "version": self.version,
            "module": self.module,
            "entry_point": self.entry_point,
        }


@dataclass(frozen=True)
class PluginStatus:
    """Outcome of loading one entry point: ``loaded`` or ``failed`` with the reason."""

    origin: PluginOrigin
    status: str
    error: str | None = None

    def as_dict(self) -> dict[str, str | None]:
        return {**self.origin.as_dict(), "status": self.status, "error": self.error}


@dataclass(frozen=True)
class Registered:
    """A spec together with the plugin that registered it."""

    spec: ComponentSpec
    origin: PluginOrigin


def kind_label(kind: str) -> str:
    """Human name of a kind key: ``reset_source`` -> ``reset source``."""
    return SPEC_TYPES[kind].kind


def suggest(name: str, valid: list[str]) -> str | None:
    """The closest valid name to ``name``, or None when nothing is close."""
    for candidate in valid:
        if candidate.lower() == name.lower():
            return candidate
    matches = difflib.get_close_matches(name, valid, n=1, cutoff=0.6)
    return matches[0] if matches else None


def unknown_name_message(label: str, name: str, valid: list[str]) -> str:
    """``unknown reset source 'sgz'; did you mean 'sgs'? valid: er, fi, gc, rxr_tree, sgs``."""
    message = f"unknown {label} {name!r}"
    close = suggest(name, valid)
    if close is not None:
        message += f"; did you mean {close!r}?"
    else:
        message += ";"
    return f"{message} valid: {', '.join(valid) if valid else '(none registered)'}"


class Registry:
    """Components by kind and name, plus the load status of every plugin."""

    def __init__(self) -> None:
        self._entries: dict[str, dict[str, Registered]] = {kind: {} for kind in SPEC_TYPES}
        self.plugins: list[PluginStatus] = []

    def add(self, spec: ComponentSpec, origin: PluginOrigin) -> None:
        kind = kind_of(spec)
        existing = self._entries[kind].get(spec.name)
        if existing is not None:
            raise DuplicateComponentError(
                f"{spec.kind} {spec.name!r} is registered twice: by {existing.origin.label()} "
                f"and by {origin.label()}; uninstall one of them or rename the component"
            )
        self._entries[kind][spec.name] = Registered(spec, origin)

    def names(self, kind: str) -> list[str]:
        return sorted(self._entries[kind])

    def entries(self, kind: str) -> Iterator[Registered]:
        for name in self.names(kind):
            yield self._entries[kind][name]

    def entry(self, kind: str, name: str) -> Registered:
        try:
            return self._entries[kind][name]
        except KeyError:
            raise UnknownComponentError(
                unknown_name_message(kind_label(kind), name, self.names(kind))
            ) from None

    def get(self, kind: str, name: str) -> ComponentSpec:
        return self.entry(kind, name).spec

    def failed_plugins(self) -> list[PluginStatus]:
        return [p for p in self.plugins if p.status == "failed"]


def kind_of(spec: ComponentSpec) -> str:
    """The kind key of a spec instance."""
    for kind, spec_type in SPEC_TYPES.items():
        if isinstance(spec, spec_type):
            return kind
    raise TypeError(f"{type(spec).__name__} is not a registered spec type")
