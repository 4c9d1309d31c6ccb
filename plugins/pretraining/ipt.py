"""``ipt``: imitation pre-training (paper Alg. 3).

1. Demonstrations: the tree paths the task extracts (the same tree the ``rxr_tree`` reset
   source uses, from the shared cache). For every state ``x_k`` on a path, the observation
   at ``x_k`` is labelled with the paper's ``a_k = beta (q_{k+1} - q_k)``, beta = 2,
   expressed in policy action units (divided by the action scale) and clipped to the
   action space, where ``x_{k+1}`` is its successor on the first path through it in the
   task's order (for gait: the most-rotated path), so every state is one demonstration with
   one label.
2. Behaviour cloning: the actor's mean action regresses the labels (MSE), up to
   ``bc_epochs`` epochs of Adam on four fifths of the demonstrations; the actor kept is the
   one of the epoch with the lowest error on the fifth held out (epoch 0: the untrained
   actor), so cloning goes only as far as it generalises to states it did not see.
   The actor's observation normalisation is set first, from rollouts of the untrained
   policy on the training resets (the statistics PPO gives an actor after its first batch).
3. Critic pre-training: rollouts of the imitation policy (``critic_steps`` environment steps,
   paper: 2M) train the critic on lambda = 1 returns (bootstrapped only where a batch cuts an
   episode), so PPO does not start from a random critic that would wash the imitation policy
   out.

It reports the actor's MSE on its training pairs and on the held-out pairs before and after
cloning, the epoch kept, the floor (the lowest MSE any policy can reach on the pairs), and
the critic's value loss on a held-out batch of imitation rollouts before and after.

Version 4: the actor's observation normalisation comes from one PPO batch of the untrained
policy's rollouts on the training resets (:func:`observe_rollouts`), not from the
demonstrations. Version 3 set it from the demonstrations, where every state is observed as an
episode started there, so the setpoint inputs (``q_setpoint - s0``) are all 0: their spread
was about 1e-4 of the clip, and in training, where the setpoints move, every one of them read
+-5 through first-layer weights cloning had never trained. That, not the labels, is why the
v3 cloned actor dropped every evaluation state (December 22: ``--set train_steps=1`` returned
-46.64 with drop 1.00, the untrained actor +7.86 / 0.06).

Version 3: early stopping on held-out demonstrations. Measured on the cube's small-budget
tree (662 pairs, labels saturated on 46 % of joints), cloning every pair for 200 epochs
brought the training MSE from 0.61 to 0.40 and the held-out MSE to 0.72, above the 0.61 of
predicting zero: the labels of one state do not predict another's, cloning memorised noise,
and PPO started from a policy moving every joint at about 0.1 rad per step (rxr_ipt -40.3
against rxr's -22.5 on the evaluation set, both with PyTorch's default initialisation).

Version 2: one label per state. Version 1 labelled every edge of every path, and a G-RRT
tree is bushy where it grows (the node nearest the samples collects many children, each a
random action from it): at the small budget 1,599 edges started from 280 distinct states,
so most states carried several unrelated labels, the MSE floor was 0.41 against 0.60 before
cloning, and cloning could only learn their mean.
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Callable, Iterable
from dataclasses import asdict
from typing import Any

import numpy as np
import torch

from rxr_bench.errors import UsageError
from rxr_bench.pretraining import PretrainContext, Pretrainer
from rxr_bench.progress import Progress
from rxr_bench.task import ACTION_SCALE
from rxr_bench.training.ppo import (
    LEARNING_THREADS,
    GaussianActor,
    PPOConfig,
    torch_threads,
    value_targets,
)
from rxr_bench.tree.forest import grow_forest
from rxr_bench.tree.grrt import Tree, TreeParams
from rxr_bench.tree.paths import PathSet
from rxr_bench.tree.space import space_for_task

BETA = 2.0
"""Paper: beta = 2."""
BC_LEARNING_RATE = 1e-3
BC_BATCH = 256
CRITIC_EPOCHS = 8
CRITIC_BATCH = 256
CRITIC_LEARNING_RATE = 1e-3
"""Higher than PPO's: the critic starts at zero and must reach returns of order 10."""


def demonstrations(
    context: PretrainContext, beta: float = BETA, window: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """(observations, labels, states) from the task's tree paths, and where the trees came
    from: the budget's ``tree_count`` trees (seeds 0, 1, ...), as the ``rxr_tree`` source
    grows them. ``states`` numbers the demonstrated state of each pair (a state observed
    from several starts, ``window`` > 1, is several pairs of one state)."""
    budget = context.budget
    params = TreeParams(
        space=space_for_task(context.task_name),
        kmax=budget.kmax,
        batch=budget.tree_batch,
        alpha=budget.tree_alpha,
    )
    trees = grow_forest(
        context.sim, params, context.task_name, budget.tree_nodes, budget.reset_nodes,
        budget.tree_count, progress=context.progress,
    )  # fmt: skip
    pairs = [_labelled(context, g.result.tree, g.paths, beta, window) for g in trees]
    sources = [
        {
            "tree_key": g.result.key,
            "tree_path": str(g.result.path),
            "tree_nodes": len(g.result.tree),
        }
        for g in trees
    ]
    source = sources[0] if len(trees) == 1 else {"trees": sources}
    offsets = np.cumsum([0] + [int(states.max()) + 1 for _, _, states in pairs[:-1]])
    return (
        np.concatenate([observations for observations, _, _ in pairs]),
        np.concatenate([labels for _, labels, _ in pairs]),
        np.concatenate(
            [states + offset for (_, _, states), offset in zip(pairs, offsets, strict=True)]
        ),
        source,
    )


def _labelled(
    context: PretrainContext, tree: Tree, paths: PathSet, beta: float, window: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # One demonstration per state: paths share their ancestors, and a state's label is its
    # successor on the first path through it (paths come in the task's order).
    successor: dict[int, tuple[int, int]] = {}
    for path in paths.paths:
        for a, b in itertools.pairwise(path):
            successor.setdefault(int(a), (int(b), int(path[-1])))
    if not successor:
        raise RuntimeError("the tree has no path with two nodes to imitate")
    edges = {(a, b): end for a, (b, end) in successor.items()}
    first_idx = np.array([a for a, _ in edges])
    second_idx = np.array([b for _, b in edges])
    readout = context.sim.readout(tree.states[first_idx])
    if context.task_name == "reorient":
        goal = tree.quat[np.array(list(edges.values()))]
    else:
        goal = np.repeat(tree.quat[:1], len(first_idx), axis=0)
    # Each state observed as an episode started there would see it (a start-relative task's
    # joint inputs relative to the state's own setpoints): training's episodes start on
    # these path nodes. With a window, also as episodes started at each of its window - 1
    # nearest ancestors would see it on reaching it along the path.
    delta = tree.q[second_idx] - tree.q[first_idx]
    labels = np.clip(beta * delta / ACTION_SCALE, -1.0, 1.0).astype(np.float32)
    states = np.arange(len(first_idx))
    start = first_idx.copy()
    observations, pair_labels, pair_states = [], [], []
    for _ in range(window):
        have = start >= 0
        observations.append(
            context.task.policy_observation(readout[have], goal[have], tree.target[start[have]])
        )
        pair_labels.append(labels[have])
        pair_states.append(states[have])
        start = np.where(have, tree.parent[np.maximum(start, 0)], -1)
    return (
        np.concatenate(observations).astype(np.float32),
        np.concatenate(pair_labels),
        np.concatenate(pair_states),
    )


def squared_error(
    predict: Callable[[torch.Tensor], torch.Tensor], inputs: torch.Tensor, targets: torch.Tensor
) -> float:
    """Mean squared error of ``predict(inputs)`` against ``targets``, without gradients."""
    with torch.no_grad():
        return float(((predict(inputs) - targets) ** 2).mean())


def fit(
    predict: Callable[[torch.Tensor], torch.Tensor],
    parameters: Iterable[torch.nn.Parameter],
    inputs: torch.Tensor,
    targets: torch.Tensor,
    *,
    epochs: int,
    batch: int,
    learning_rate: float,
    seed: int,
    after_epoch: Callable[[int], None] | None = None,
) -> None:
    """Mean-squared regression of ``predict(inputs)`` on ``targets``: Adam over shuffled
    minibatches, on LEARNING_THREADS torch threads (behaviour cloning and the critic alike);
    ``after_epoch(e)`` is called after epoch e (1-based)."""
    optimizer = torch.optim.Adam(parameters, lr=learning_rate)
    generator = torch.Generator().manual_seed(seed)
    with torch_threads(LEARNING_THREADS):
        for epoch in range(1, epochs + 1):
            order = torch.randperm(len(inputs), generator=generator)
            for start in range(0, len(inputs), batch):
                index = order[start : start + batch]
                loss = ((predict(inputs[index]) - targets[index]) ** 2).mean()
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
            if after_epoch is not None:
                after_epoch(epoch)


HELD_OUT = 5
"""One demonstration in HELD_OUT is held out to choose the cloning epoch."""


def _split(pairs: int, seed: int, states: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(held-out, training) pair indices: every HELD_OUT-th state in a seeded order, with all
    of its pairs; each set in that order (the training set's order is the one cloning
    shuffles from)."""
    keys = np.arange(pairs) if states is None else states
    names = np.unique(keys)
    order = names[np.random.default_rng(seed).permutation(len(names))]
    held_names = order[: max(1, len(order) // HELD_OUT)]
    rank = np.empty(int(names.max()) + 1, dtype=int)
    rank[order] = np.arange(len(order))
    by_rank = np.argsort(rank[keys], kind="stable")  # one pair per state: the order itself
    is_held = np.isin(keys[by_rank], held_names)
    held, rest = by_rank[is_held], by_rank[~is_held]
    return held, (rest if len(rest) else held)


def clone(
    actor: GaussianActor,
    observations: np.ndarray,
    labels: np.ndarray,
    *,
    epochs: int,
    seed: int,
    states: np.ndarray | None = None,
) -> dict[str, float]:
    """Behaviour cloning with early stopping: fit the actor's mean action to the labels of
    all but every HELD_OUT-th demonstrated state (in a seeded order; ``states`` numbers the
    state of each pair, default one state per pair), keep the weights of the epoch with the
    lowest held-out MSE (0: the actor as given). Returns the figures. The actor's
    observation normalisation is left as given (:func:`observe_rollouts` sets it from the
    observations training will see, not from the demonstrations')."""
    held, train = _split(len(observations), seed, states)
    device = actor.log_std.device  # the trainer's (a resident environment's device)
    obs, target = torch.from_numpy(observations).to(device), torch.from_numpy(labels).to(device)
    train_obs, train_target = obs[train], target[train]
    held_obs, held_target = obs[held], target[held]
    train_before = squared_error(actor.mean_action, train_obs, train_target)
    held_before = squared_error(actor.mean_action, held_obs, held_target)
    best = {"error": held_before, "epoch": 0}
    weights = copy.deepcopy(actor.net.state_dict())

    def keep_best(epoch: int) -> None:
        error = squared_error(actor.mean_action, held_obs, held_target)
        if error < best["error"]:
            best.update(error=error, epoch=epoch)
            weights.update(copy.deepcopy(actor.net.state_dict()))

    fit(actor.mean_action, actor.net.parameters(), train_obs, train_target, epochs=epochs,
        batch=BC_BATCH, learning_rate=BC_LEARNING_RATE, seed=seed,
        after_epoch=keep_best)  # fmt: skip
    actor.net.load_state_dict(weights)
    return {
        "bc_mse_before": train_before,
        "bc_mse_after": squared_error(actor.mean_action, train_obs, train_target),
        "bc_heldout_before": held_before,
        "bc_heldout_after": best["error"],
        "bc_epoch_kept": best["epoch"],
        "bc_heldout_pairs": len(held),
    }


def observe_rollouts(context: PretrainContext) -> int:
    """Set the actor's observation normalisation from one PPO batch of the untrained
    policy's rollouts on the training resets (the statistics PPO's first update gives an
    actor that was not pre-trained), and return the steps taken. Not from the
    demonstrations: each path state is observed as an episode started there, where the
    setpoints are the start's, so the setpoint inputs are all 0 there; normalised by their
    near-zero spread, any setpoint motion in training reads as the clip (5), through
    first-layer weights cloning never trained (ipt v3: the cloned actor dropped every
    evaluation state)."""
    env, net = context.env, context.net
    frames = env.batch.n * context.budget.rollout_steps
    collector = net.collector(env, frames, frames)
    try:
        for batch in collector:
            net.actor.update_norm(batch.get("observation"))
    finally:
        collector.shutdown()
    return frames


def label_spread(observations: np.ndarray, labels: np.ndarray) -> float:
    """The lowest MSE any policy can reach on these pairs: a node with several children in
    the tree is one observation with several labels, and the best a policy can do there is
    their mean."""
    groups: dict[bytes, list[np.ndarray]] = {}
    for observation, label in zip(observations, labels, strict=True):
        groups.setdefault(observation.tobytes(), []).append(label)
    spread = sum(float(((np.array(g) - np.mean(g, axis=0)) ** 2).sum()) for g in groups.values())
    return spread / labels.size


class ImitationPretraining(Pretrainer):
    def __init__(self, context: PretrainContext, beta: float = BETA, window: int = 1) -> None:
        if window < 1:
            raise UsageError(f"ipt window must be at least 1 (path nodes), got {window}")
        if window > 1 and not context.task.start_relative:
            raise UsageError(
                f"ipt window {window} needs a task observed relative to the episode's start; "
                f"task '{context.task_name}' is not (use window=1)"
            )
        self.beta = beta
        self.window = int(window)

    def run(self, context: PretrainContext) -> dict[str, Any]:
        observations, labels, states, source = demonstrations(context, self.beta, self.window)
        norm_steps = observe_rollouts(context)
        cloning = clone(context.net.actor, observations, labels,
                        epochs=context.budget.bc_epochs, seed=context.seed,
                        states=states)  # fmt: skip
        critic = self._pretrain_critic(context)
        return {
            "pairs": len(observations),
            "states": len(np.unique(states)),
            "distinct_observations": len({o.tobytes() for o in observations}),
            "norm_steps": norm_steps,
            **cloning,
            "bc_mse_floor": label_spread(observations, labels),
            **critic,
            **source,
        }

    def _pretrain_critic(self, context: PretrainContext) -> dict[str, float]:
        """Alg. 3, value pre-training: collect rollouts of the imitation policy, then regress
        the critic on their returns. The returns are lambda = 1 (Monte Carlo) returns,
        bootstrapped with the untrained critic only where a batch cuts an episode, so the
        targets are fixed and the regression is well posed. One copy in five is held out to
        measure the value loss before and after."""
        env, net = context.env, context.net
        frames = env.batch.n * 64
        iterations = max(2, math.ceil(context.budget.critic_steps / frames))
        collector = net.collector(env, frames, iterations * frames)
        fixed = PPOConfig(**{**asdict(context.config), "lmbda": 1.0})
        observations, targets = [], []
        bar = Progress(iterations * frames, "IPT critic rollouts", "step", enabled=context.progress)
        try:
            for batch in collector:
                batch = value_targets(batch, net, fixed)
                observations.append(batch.get("critic_observation"))
                targets.append(batch.get("value_target"))
                bar.update(frames)
        finally:
            bar.close()
            collector.shutdown()
        obs = torch.cat(observations, dim=1)  # [copies, steps, features]
        target = torch.cat(targets, dim=1)
        held = torch.arange(env.batch.n, device=obs.device) % 5 == 0
        train_obs, train_target = (
            obs[~held].reshape(-1, obs.shape[-1]),
            target[~held].reshape(-1, 1),
        )
        test_obs, test_target = obs[held].reshape(-1, obs.shape[-1]), target[held].reshape(-1, 1)
        critic = net.critic
        critic.norm.update(train_obs)
        before = squared_error(critic, test_obs, test_target)
        fit(critic, critic.net.parameters(), train_obs, train_target, epochs=CRITIC_EPOCHS,
            batch=CRITIC_BATCH, learning_rate=CRITIC_LEARNING_RATE, seed=context.seed)  # fmt: skip
        return {
            "critic_steps": iterations * frames,
            "critic_loss_before": before,
            "critic_loss_after": squared_error(critic, test_obs, test_target),
        }
