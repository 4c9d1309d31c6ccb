"""Budgets: named, versioned amounts of compute. A run records the budget it used.

Every field can be overridden on the command line (``--set train_steps=20000``); an
overridden budget is recorded as ``<name>+custom`` with the values actually used, so it never
shares a leaderboard cell with the named one.

Sizes on a 2-core machine (measured): the gait environment steps at ~1,400-1,700 env
steps/s batched (16 copies, MuJoCo, 2 threads); PPO trains at ~700-1,000 env steps/s
including updates and resets. ``small`` (version 3), rxr_ipt on the cube from an empty tree
cache, took 13 min 34 s: the 4,000-node tree 3.3 min (~20 nodes/s), the whole-episode check
of its 2,400 path nodes 3.4 min (~12 states/s; 1,931 hold), imitation pre-training under
1 min, 251,904 PPO steps in 350 s, the 1,000-node evaluation tree and its check 1.1 min, the
evaluation 6 s. With the trees and their checks cached a run takes about 7 minutes.
``small`` version 4 replaces the 1,000-node evaluation tree (1.1 min) by eight 500-node trees
and their checks (271 s measured with two training runs beside them, about 3.5 min more
alone), so from an empty cache the main job should take about 17 minutes alone; measured
only with another training run beside it the whole time: 28 min 13 s (251,904 PPO steps in
628 s; December 18). ``mini``
(98k steps, a 1,500-node tree) is the largest budget whose table of 4 methods x 2 objects x 3
seeds finished in about an hour on 2 cores: 53 min for those 24 runs, two at a time with one
simulator thread each (trees already cached).

``medium`` (version 1; version 2 changed only its evaluation set) is sized for at most 2
hours per run on 2 cores from an empty cache, from the rates above: the 10,000-node tree ~8
min, the check of its 6,000 path nodes ~8.5 min, 4M PPO steps ~70-95 min, the rest a few
minutes. Measured on December 18 (rxr_ipt, cube): the tree at ~21 nodes/s, the check of its
3,478 distinct path states at ~9 states/s (6.5 min), PPO at 1,090 env steps/s alone (4M
steps in about 61 min): about 80 minutes from an empty cache (docs/learning.md). Its
evaluation set is ``small``'s (the same evaluation trees and episodes give the same states),
so the two budgets' figures describe the same states, in separate tables.

Version history: 2 (all budgets) added the evaluation set (``eval_tree_nodes``,
``eval_episodes`` episodes from its paths instead of repeats of the initial grasp). 3
(``small``): a 4,000-node tree with 2,400 path nodes for resets and imitation (was 1,500 and
300), and a 1,000-node evaluation tree (was 2,000). With one label per state (IPT v2) and only
states that hold a whole episode (rxr_tree v2), version 2's sizes would leave about 40
demonstrations (the distinct states on the cube tree's 300 path nodes) and fewer than 300
resets; version 3 gives 662 demonstrations and 1,931 resets on the cube, and the
whole-episode checks fit in the main job's 20 minutes with the smaller evaluation tree (119
of its 199 path nodes hold, for the 32 evaluation episodes). 3 (``smoke``): revolutions
trials of 10 s (``trial_seconds``; every other budget keeps the protocol's 60 s), so the
test suite's PyBullet runs evaluate in seconds. 4 (``small``, ``smoke``), 2 (``mini``,
``medium``): the evaluation set is drawn from several evaluation trees (``eval_tree_count``:
eight of 500 nodes for ``small`` and ``medium``, four of 500 for ``mini``, two of 30 for
``smoke``; evaluation set v3). The eight evaluation trees and their checks add about 3.5
minutes to a run from an empty cache. 5 (``small``): the training trees (the ``rxr_tree``
resets and IPT's demonstrations) grow with a third of the paper's action noise,
``tree_alpha`` 0.05 (was 0.15). The evaluation set is unchanged (its trees keep 0.15), so
version 5's figures are on version 4's states, and the states a run is evaluated on come
from trees grown unlike the one it trained on. 3 (``medium``): its training trees grow at
0.05 as ``small`` v5's do, so the two budgets differ only in compute (``mini`` and
``paper`` keep 0.15). No budget validates during training by default
(``validation_states``, ``validation_every``; :mod:`rxr_bench.training.validation`): ``--set``
turns it on.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from rxr_bench.errors import UsageError
from rxr_bench.registry import unknown_name_message


@dataclass(frozen=True)
class Budget:
    name: str
    version: str
    tree_nodes: int
    """G-RRT tree size (paper: 10^5)."""
    reset_nodes: int
    """Nodes taken from the best tree paths for resets and imitation (paper: 2x10^4)."""
    kmax: int
    train_steps: int
    """PPO environment steps (paper: 50M-200M)."""
    num_envs: int
    rollout_steps: int
    """Steps per copy per PPO iteration: a batch is num_envs * rollout_steps frames."""
    ppo_epochs: int
    minibatch: int
    bc_epochs: int
    """IPT behaviour-cloning epochs over the tree pairs."""
    critic_steps: int
    """IPT critic pre-training environment steps (paper: 2M)."""
    eval_episodes: int
    """Episodes of the evaluation set (:mod:`rxr_bench.evaluation.evalset`)."""
    eval_tree_nodes: int
    """Nodes of the evaluation trees together, grown with their own seeds, whose paths give
    the evaluation set: the paper validates on paths of its largest tree."""
    seeds: int
    """Seeds a leaderboard cell needs."""
    gc_anneal_steps: int
    """Gravity curriculum length (paper: 50M)."""
    sgs_pool: int
    eval_tree_count: int = 1
    """Evaluation trees the evaluation set is drawn from in equal shares (and the validation
    set from as many of its own)."""
    tree_count: int = 1
    """Training trees grown (seeds 0, 1, ...); ``tree_nodes`` and ``reset_nodes`` are shared
    among them."""
    validation_states: int = 0
    """States of the validation set (:mod:`rxr_bench.training.validation`); 0 = no
    validation, the run is evaluated with its last weights."""
    validation_every: int = 0
    """PPO steps between validations (and once before the first update)."""
    tree_batch: int = 1
    """G-RRT expansions drawn together (``TreeParams.batch``): 1 in every budget, Alg. 1 as
    written; ``--set tree_batch=16 --set kmax=1024`` is the paper's 16 x 1024 parallel
    samples, for a GPU backend (another tree)."""
    tree_alpha: float = 0.15
    """G-RRT action noise (rad): the standard deviation of each joint's setpoint change on a
    tree edge, for the training trees (the ``rxr_tree`` source's ``alpha`` and IPT's
    demonstrations) but not the evaluation trees, which stay the evaluation set's (0.15).
    The paper's 0.15 by default; ``small`` (version 5) and ``medium`` (version 3) grow their
    training trees at 0.05, whose edges a policy can follow within its action limit (0.15 rad
    per step): 3 % of their path edges move a setpoint by more than one full action, against
    98 % at 0.15, and rxr_ipt and rxr trained on them keep the evaluation states better than
    holding still, where at 0.15 they did not (docs/learning.md, "A tree a policy can follow",
    rows AC1-AC6)."""
    grasp_share: float = 0.0
    """Share of the ``rxr_tree`` resets drawn from a pool of ``sgs_pool`` settled grasps of
    the stable grasp sampler instead of the tree's paths (0 in every budget: R×R's resets
    as the paper draws them)."""
    few_tips_share: float = 0.0
    """Share of the ``rxr_tree`` resets drawn from the tree that come from its states touching
    the object with three fingertips or fewer, the grasps the evaluation's pinches start from
    (0 in every budget: uniform over the tree's reset states)."""
    sgs_roll_noise: float = 0.2
    """The ``sgs`` source's closing roll per finger, within +-this (rad): sgs v2's 0.2 in
    every budget. The ``rxr_tree`` pool of ``grasp_share`` does not take it (its grasps keep
    sgs's default 0.2)."""
    trial_seconds: int = 60
    """Longest trial of the revolutions protocol in a run's own evaluation (the paper's real
    hand: until the object falls; 60 s caps it). Only ``smoke`` shortens it."""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


BUDGETS: dict[str, Budget] = {
    "smoke": Budget(
        name="smoke", version="4", tree_nodes=40, reset_nodes=20, kmax=8,
        train_steps=3072, num_envs=8, rollout_steps=64, ppo_epochs=2, minibatch=256,
        bc_epochs=30, critic_steps=1024, eval_episodes=10, eval_tree_nodes=60, seeds=1,
        gc_anneal_steps=2048, sgs_pool=16, trial_seconds=10, eval_tree_count=2,
    ),
    "mini": Budget(
        name="mini", version="2", tree_nodes=1500, reset_nodes=300, kmax=16,
        train_steps=98_304, num_envs=16, rollout_steps=128, ppo_epochs=4, minibatch=1024,
        bc_epochs=200, critic_steps=32_768, eval_episodes=32, eval_tree_nodes=2000, seeds=3,
        gc_anneal_steps=80_000, sgs_pool=256, eval_tree_count=4,
    ),
    "small": Budget(
        name="small", version="5", tree_nodes=4000, reset_nodes=2400, kmax=16,
        train_steps=250_000, num_envs=16, rollout_steps=128, ppo_epochs=4, minibatch=1024,
        bc_epochs=200, critic_steps=32_768, eval_episodes=32, eval_tree_nodes=4000, seeds=3,
        gc_anneal_steps=200_000, sgs_pool=256, eval_tree_count=8, tree_alpha=0.05,
    ),
    "medium": Budget(
        name="medium", version="3", tree_nodes=10_000, reset_nodes=6000, kmax=16,
        train_steps=4_000_000, num_envs=16, rollout_steps=128, ppo_epochs=4, minibatch=1024,
        bc_epochs=200, critic_steps=100_000, eval_episodes=32, eval_tree_nodes=4000, seeds=3,
        gc_anneal_steps=2_000_000, sgs_pool=1024, eval_tree_count=8, tree_alpha=0.05,
    ),
    "paper": Budget(
        name="paper", version="2", tree_nodes=100_000, reset_nodes=20_000, kmax=16,
        train_steps=100_000_000, num_envs=1024, rollout_steps=32, ppo_epochs=5,
        minibatch=32_768, bc_epochs=500, critic_steps=2_000_000, eval_episodes=100,
        eval_tree_nodes=100_000, seeds=5, gc_anneal_steps=50_000_000, sgs_pool=20_000,
    ),
}  # fmt: skip
DEFAULT_BUDGET = "small"


RESET_SOURCE_FIELDS: dict[str, str] = {
    "tree_nodes": "nodes",
    "reset_nodes": "reset_nodes",
    "tree_count": "trees",
    "kmax": "kmax",
    "tree_batch": "batch",
    "sgs_pool": "pool",
    "gc_anneal_steps": "anneal_steps",
    "tree_alpha": "alpha",
    "grasp_share": "grasp_share",
    "few_tips_share": "few_tips_share",
    "sgs_roll_noise": "roll_noise",
}
"""Budget field -> the reset-source option it sizes (each source takes those it declares)."""


def reset_source_sizes(budget: Budget) -> dict[str, int | float]:
    """The reset-source options a budget sizes (each source takes those it declares)."""
    return {option: getattr(budget, key) for key, option in RESET_SOURCE_FIELDS.items()}


def unused_reset_fields(budget: Budget, taken: set[str]) -> list[str]:
    """The reset-source fields ``budget`` sets away from its named budget (``--set``) whose
    option is not in ``taken`` (the options the run's reset source declares and its method
    does not fix itself): overrides that change nothing in this run. Empty for a named
    budget, or one whose base name is not a known budget."""
    base = BUDGETS.get(budget.name.removesuffix("+custom"))
    if base is None:
        return []
    return [
        key
        for key, option in RESET_SOURCE_FIELDS.items()
        if getattr(budget, key) != getattr(base, key) and option not in taken
    ]


def unused_reset_fields_warning(
    budget: Budget, source: str, declared: Iterable[str], fixed: Iterable[str] = ()
) -> str | None:
    """One line naming the ``--set`` reset-source fields that reset source ``source`` (whose
    options are ``declared``; ``fixed`` those its method sets itself) does not take, or None
    when every such override reaches it. A warning, not an error: a sweep passes one
    ``--set`` list to every method, and each source takes what it declares."""
    taken = set(declared) - set(fixed)
    unused = unused_reset_fields(budget, taken)
    if not unused:
        return None
    names = ", ".join(f"{key}={getattr(budget, key):g}" for key in unused)
    takes = sorted(k for k, option in RESET_SOURCE_FIELDS.items() if option in taken)
    return (
        f"warning: --set {names} changes nothing in this run: reset source '{source}' "
        f"takes {', '.join(takes) if takes else 'no budget field'}"
    )


def get_budget(name: str) -> Budget:
    try:
        return BUDGETS[name]
    except KeyError:
        raise UsageError(unknown_name_message("budget", name, sorted(BUDGETS))) from None


OFF_WHEN_ZERO = frozenset(f.name for f in fields(Budget) if f.default in (0, 0.0))
"""Fields whose 0 means "off" (``grasp_share``, ``few_tips_share``, the validation fields):
``--set KEY=0`` switches them off, on a budget that turns them on or a command line that
names them."""


def _parse_field(key: str, kind: Any, text: str) -> int | float:
    """One override's value: a positive number of the field's type (or 0 where that is
    off)."""
    is_float = kind in (float, "float")
    try:
        value: int | float = float(text) if is_float else int(text)
    except ValueError:
        expects = "a number" if is_float else "an integer"
        raise UsageError(f"budget field {key!r} expects {expects}, got {text!r}") from None
    if key in OFF_WHEN_ZERO:
        if not 0.0 <= value < float("inf"):
            raise UsageError(f"budget field {key!r} must be 0 (off) or positive, got {text!r}")
    elif is_float and not 0.0 < value < float("inf"):
        raise UsageError(f"budget field {key!r} must be positive, got {text!r}")
    elif not is_float and value < 1:
        raise UsageError(f"budget field {key!r} must be at least 1, got {value}")
    return value


def override(budget: Budget, pairs: list[str]) -> Budget:
    """Apply ``KEY=VALUE`` overrides; the result is named ``<name>+custom``."""
    if not pairs:
        return budget
    types = {f.name: f.type for f in fields(Budget)}
    changes: dict[str, Any] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep:
            raise UsageError(f"budget override {pair!r} must be KEY=VALUE")
        if key not in types or key in ("name", "version"):
            valid = ", ".join(k for k in types if k not in ("name", "version"))
            raise UsageError(f"unknown budget field {key!r}; valid: {valid}")
        changes[key] = _parse_field(key, types[key], text)
    changed = {k: v for k, v in changes.items() if getattr(budget, k) != v}
    if not changed:
        return budget
    return replace(budget, name=f"{budget.name}+custom", **changed)
