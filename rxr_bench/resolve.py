"""Resolving the names of a run request into registered components, and validating them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from rxr_bench.budgets import Budget, unused_reset_fields_warning
from rxr_bench.errors import NotBuiltError, PluginError, UsageError
from rxr_bench.registry import Registered, Registry
from rxr_bench.specs import MethodSpec, ResetSourceSpec


@dataclass(frozen=True)
class RunRequest:
    """What the user asked for, by name."""

    method: str
    task: str
    object: str
    simulator: str = "mujoco"
    seed: int = 0
    task_options: dict[str, Any] = field(default_factory=dict)
    """Task options given on the command line (``--task-option``), typed."""
    ppo: dict[str, Any] = field(default_factory=dict)
    """PPO hyper-parameters that differ from the defaults (``--ppo``), typed."""


@dataclass(frozen=True)
class ResolvedRun:
    """Every component a run composes, with the plugin each came from."""

    request: RunRequest
    method: Registered
    reset_source: Registered | None
    """None for a reference policy, which trains nothing."""
    pretraining: Registered | None
    task: Registered
    object: Registered
    simulator: Registered

    def components(self) -> dict[str, Registered]:
        parts = {"method": self.method}
        if self.reset_source is not None:
            parts["reset_source"] = self.reset_source
        parts.update(task=self.task, object=self.object, simulator=self.simulator)
        if self.pretraining is not None:
            parts["pretraining"] = self.pretraining
        return parts

    def not_built(self) -> list[str]:
        """Labels of the components that are registered but not implemented yet."""
        return [
            f"{entry.spec.kind} '{entry.spec.name}'"
            for entry in self.components().values()
            if not entry.spec.built
        ]

    def require_built(self) -> None:
        missing = self.not_built()
        if missing:
            raise NotBuiltError(f"cannot run yet, not built: {', '.join(missing)}")

    def unused_reset_fields_warning(self, budget: Budget) -> str | None:
        """The warning line for ``--set`` reset-source fields this run's reset source does
        not take (:func:`~rxr_bench.budgets.unused_reset_fields_warning`); None when all
        reach it, or for a reference policy, which has no reset source and trains nothing."""
        if self.reset_source is None:
            return None
        spec = self.reset_source.spec
        return unused_reset_fields_warning(
            budget, spec.name, spec.defaults(), self.method.spec.reset_source_options
        )

    def as_dict(self) -> dict[str, object]:
        return {
            "request": {
                "method": self.request.method,
                "task": self.request.task,
                "object": self.request.object,
                "simulator": self.request.simulator,
                "seed": self.request.seed,
                "task_options": dict(self.request.task_options),
                "ppo": dict(self.request.ppo),
            },
            "components": {
                key: {
                    "name": entry.spec.name,
                    "version": entry.spec.version,
                    "built": entry.spec.built,
                    "plugin": entry.origin.as_dict(),
                }
                for key, entry in self.components().items()
            },
        }


def _method_part(registry: Registry, method: Registered, kind: str, name: str) -> Registered:
    """A component a method names; a dangling name is the method plugin's fault."""
    try:
        return registry.entry(kind, name)
    except UsageError as exc:
        raise PluginError(
            f"method '{method.spec.name}' from {method.origin.label()} is broken: {exc}"
        ) from None


def resolve_run(registry: Registry, request: RunRequest) -> ResolvedRun:
    """Look every name up and check the combination makes sense; raise on the first problem."""
    method = registry.entry("method", request.method)
    task = registry.entry("task", request.task)
    obj = registry.entry("object", request.object)
    simulator = registry.entry("simulator", request.simulator)
    spec = method.spec
    assert isinstance(spec, MethodSpec)
    reset_source = (
        _method_part(registry, method, "reset_source", spec.reset_source)
        if spec.reset_source is not None
        else None
    )
    pretraining = (
        _method_part(registry, method, "pretraining", spec.pretraining)
        if spec.pretraining is not None
        else None
    )
    assert reset_source is None or isinstance(reset_source.spec, ResetSourceSpec)
    served = reset_source.spec.tasks if reset_source is not None else ()
    if reset_source is not None and served and request.task not in served:
        raise UsageError(
            f"method '{spec.name}' cannot run task '{request.task}': its reset source "
            f"'{reset_source.spec.name}' serves only {', '.join(served)}"
        )
    if request.seed < 0:
        raise UsageError(f"seed must be a non-negative integer, got {request.seed}")
    task.spec.require_options(request.task_options)
    return ResolvedRun(
        request=request,
        method=method,
        reset_source=reset_source,
        pretraining=pretraining,
        task=task,
        object=obj,
        simulator=simulator,
    )
