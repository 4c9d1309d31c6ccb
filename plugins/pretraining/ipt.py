"""``ipt``: imitation pre-training (paper Alg. 3).

1. Demonstrations: the tree paths the task extracts (the same tree the ``rxr_tree`` reset
   source uses, from the shared cache). For every state ``x_k`` on a path, the observation
   at ``x_k`` is labelled with the paper's ``a_k = beta (q_{k+1} - q_k)``, beta = 2,
   expressed in policy action units (divided by the action scale) and clipped to the
   action space, where ``x_{k+1}`` is its successor on the first path through it in the
   task's order (for gait: the most-rotated path), so every state is one demonstration with
   one label.
2. Behaviour cloning: the actor's mean action regresses the labels (MSE), up to
   ``bc_epochs`` epochs of Adam on four fifths of the demonstrated states; the actor kept is
   the one, among those after the :func:`check_epochs` (epoch 0: the untrained actor), whose
   deterministic policy returns the most in closed loop, one episode from each of up to 32
   of the states held out (:func:`closed_loop_return`), so cloning goes only as far as it
   makes a policy that does better on states it did not see than the one it started from.
   The actor's observation normalisation is set first, from rollouts of the untrained
   policy on the training resets (the statistics PPO gives an actor after its first batch).
   When the actor kept is the untrained one, pre-training keeps nothing and the run trains
   as ``rxr`` does (version 6, below).
3. Critic pre-training, when cloning kept an epoch after 0: rollouts of the imitation
   policy (``critic_steps`` environment steps, paper: 2M) train the critic on lambda = 1
   returns over each copy's whole trajectory, so PPO does not start from a random critic
   that would wash the imitation policy out. With the untrained actor kept there is no
   imitation policy to protect, and the critic is left as PPO would start it.

It reports the actor's MSE on its training pairs and on the held-out pairs before and after
cloning, the epoch kept and each checked epoch's closed-loop return (``bc_closed_loop``), the
floor (the lowest MSE any policy can reach on the pairs), and the critic's value loss on a
held-out batch of imitation rollouts before and after.

Version 6: when the closed-loop check keeps the untrained actor, the scheme says so
(:data:`~rxr_bench.pretraining.KEPT_NOTHING`) and the harness puts back what its rollouts
changed (the actor's normalisation, the training environment's episodes, random streams and
reset source), so PPO trains number for number as ``rxr`` does. Before it, an rxr_ipt run
that kept nothing still differed from rxr in the state its rollouts left those in, and its
seeds returned +13.93 / +9.97 / +5.84 on the cube's evaluation set against rxr's +17.16 /
+15.39 / +15.79 (docs/learning.md rows AE5-AE8): a difference the method comparison read
as IPT's, from pre-training that had kept nothing.

Version 5: the epoch is chosen by the closed-loop return on held-out states, not by the
held-out MSE, and the critic is pre-trained only for a cloned actor, on Monte Carlo returns
over whole trajectories. On the main job's tree (small v5, cube, seed 0) the held-out MSE
barely moves (0.2152 at epoch 0, 0.2111 at v4's epoch 94), while in closed loop every
epoch checked is far worse than the untrained actor: +30.6 from the 32 held-out states at
epoch 0, +10.7 after one epoch, -21.0 after 50 (``pretraining.json``, ``bc_closed_loop``;
from training resets and the evaluation set alike, ``docs/measurements/ipt_closed_loop.py``).
What cloning learns of these labels is about their mean, a drift of the setpoints that a
deterministic policy applies at every step. A critic pre-trained on the untrained actor's
rollouts then changed the evaluation return by -8.8 / +3.8 / -0.3 on seeds 0 / 1 / 2 (mean
-1.8; seed 0: +5.15 with it, +13.93 without; docs/learning.md rows AE).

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
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from rxr_bench.errors import UsageError
from rxr_bench.evaluation.evalset import EvalSet
from rxr_bench.pretraining import KEPT_NOTHING, PretrainContext, Pretrainer
from rxr_bench.progress import Progress
from rxr_bench.task import ACTION_SCALE
from rxr_bench.training.ppo import (
    LEARNING_THREADS,
    GaussianActor,
    PPOConfig,
    deterministic,
    torch_threads,
    value_targets,
)
from rxr_bench.training.validation import Validator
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


@dataclass(frozen=True)
class Demonstrations:
    """IPT's demonstrations: observation-label pairs from the tree paths."""

    observations: np.ndarray
    """(pairs, features): each pair's observation."""
    labels: np.ndarray
    """(pairs, joints): each pair's action label."""
    states: np.ndarray
    """(pairs,): the demonstrated state each pair observes (a state observed from several
    starts, ``window`` > 1, is several pairs of one state)."""
    starts: np.ndarray
    """(states, ...): each demonstrated state's simulator state, by its number in ``states``
    (where closed-loop checks start episodes)."""
    goals: np.ndarray
    """(states, 4): each demonstrated state's goal."""
    source: dict[str, Any]
    """Where the trees came from."""


def demonstrations(context: PretrainContext, beta: float = BETA, window: int = 1) -> Demonstrations:
    """The demonstrations of the task's tree paths: the budget's ``tree_count`` trees (seeds
    0, 1, ...), as the ``rxr_tree`` source grows them."""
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
    parts = [_labelled(context, g.result.tree, g.paths, beta, window) for g in trees]
    sources = [
        {
            "tree_key": g.result.key,
            "tree_path": str(g.result.path),
            "tree_nodes": len(g.result.tree),
        }
        for g in trees
    ]
    offsets = np.cumsum([0] + [len(part.starts) for part in parts[:-1]])
    return Demonstrations(
        observations=np.concatenate([part.observations for part in parts]),
        labels=np.concatenate([part.labels for part in parts]),
        states=np.concatenate(
            [part.states + offset for part, offset in zip(parts, offsets, strict=True)]
        ),
        starts=np.concatenate([part.starts for part in parts]),
        goals=np.concatenate([part.goals for part in parts]),
        source=sources[0] if len(trees) == 1 else {"trees": sources},
    )


def _labelled(
    context: PretrainContext, tree: Tree, paths: PathSet, beta: float, window: int
) -> Demonstrations:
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
    return Demonstrations(
        observations=np.concatenate(observations).astype(np.float32),
        labels=np.concatenate(pair_labels),
        states=np.concatenate(pair_states),
        starts=tree.states[first_idx],
        goals=goal,
        source={},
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


class BestEpoch:
    """Early stopping's memory: the weights of ``net`` at the epoch that scored highest so
    far (epoch 0: as given; the earliest on a tie)."""

    def __init__(self, net: torch.nn.Module, score: float) -> None:
        self.net, self.score, self.epoch = net, score, 0
        self.weights = copy.deepcopy(net.state_dict())

    def offer(self, epoch: int, score: float) -> None:
        """Keep the weights as they stand if ``score`` beats the best so far."""
        if score > self.score:
            self.score, self.epoch = score, epoch
            self.weights = copy.deepcopy(self.net.state_dict())

    def restore(self) -> None:
        self.net.load_state_dict(self.weights)


CHECK_EPOCHS = (0, 1, 2, 5, 10, 20, 50, 100, 200, 500, 1000)
"""The cloning epochs whose actor a closed-loop check scores (up to the budget's
``bc_epochs``, which is always scored): every epoch's would cost an evaluation each, and the
early epochs are where cloning changes a near-zero actor most."""
CHECK_STATES = 32
"""Held-out demonstrated states a closed-loop check starts an episode from (at most)."""


def check_epochs(epochs: int) -> list[int]:
    """The epochs a closed-loop check scores in ``epochs`` of cloning."""
    return sorted({e for e in CHECK_EPOCHS if e <= epochs} | {epochs})


def clone(
    actor: GaussianActor,
    observations: np.ndarray,
    labels: np.ndarray,
    *,
    epochs: int,
    seed: int,
    states: np.ndarray | None = None,
    closed_loop: Callable[[np.ndarray], float] | None = None,
) -> dict[str, Any]:
    """Behaviour cloning with early stopping: fit the actor's mean action to the labels of
    all but every HELD_OUT-th demonstrated state (in a seeded order; ``states`` numbers the
    state of each pair, default one state per pair) and keep the weights of the epoch that
    scores best (0: the actor as given; the earliest on a tie). Without ``closed_loop`` the
    score is the held-out MSE, every epoch (ipt v3, v4); with it, ``closed_loop(held)``, the
    held-out states' numbers, scores the actor as it stands (higher is better) at the
    :func:`check_epochs` (ipt v5). Returns the figures. The actor's observation
    normalisation is left as given (:func:`observe_rollouts` sets it from the observations
    training will see, not from the demonstrations')."""
    held, train = _split(len(observations), seed, states)
    held_states = np.unique(held if states is None else states[held])
    device = actor.log_std.device  # the trainer's (a resident environment's device)
    obs, target = torch.from_numpy(observations).to(device), torch.from_numpy(labels).to(device)
    train_obs, train_target = obs[train], target[train]
    held_obs, held_target = obs[held], target[held]
    train_before = squared_error(actor.mean_action, train_obs, train_target)
    held_before = squared_error(actor.mean_action, held_obs, held_target)

    def score() -> float:
        if closed_loop is None:
            return -squared_error(actor.mean_action, held_obs, held_target)
        return closed_loop(held_states)

    best = BestEpoch(actor.net, score())
    checked = {0: best.score}
    scored = set(check_epochs(epochs)) if closed_loop is not None else None

    def keep_best(epoch: int) -> None:
        if scored is None or epoch in scored:
            checked[epoch] = score()
            best.offer(epoch, checked[epoch])

    fit(actor.mean_action, actor.net.parameters(), train_obs, train_target, epochs=epochs,
        batch=BC_BATCH, learning_rate=BC_LEARNING_RATE, seed=seed,
        after_epoch=keep_best)  # fmt: skip
    best.restore()
    figures: dict[str, Any] = {
        "bc_mse_before": train_before,
        "bc_mse_after": squared_error(actor.mean_action, train_obs, train_target),
        "bc_heldout_before": held_before,
        "bc_heldout_after": squared_error(actor.mean_action, held_obs, held_target),
        "bc_epoch_kept": best.epoch,
        "bc_heldout_pairs": len(held),
    }
    if closed_loop is not None:
        figures["bc_closed_loop"] = {str(e): v for e, v in sorted(checked.items())}
    return figures


def closed_loop_return(
    context: PretrainContext, demos: Demonstrations, count: int = CHECK_STATES
) -> Callable[[np.ndarray], float]:
    """A closed-loop score for :func:`clone`: the actor's deterministic policy run for one
    episode (the task's length, full gravity) from each of ``count`` of the held-out
    demonstrated states (drawn with the run's seed, the same for every epoch scored), scored
    by its mean return, as the ``returns`` protocol scores the evaluation set. States the
    cloning never saw: a label fitted there is worth keeping only if the policy it makes
    keeps the object and the reward better than the actor it started from."""
    policy = deterministic(context.net)

    def score(held_states: np.ndarray) -> float:
        rng = np.random.default_rng(context.seed)
        pick = np.sort(rng.choice(held_states, min(count, len(held_states)), replace=False))
        starts = EvalSet(
            task=context.task_name, object=context.sim.geometry.name,
            simulator=context.sim.name, states=demos.starts[pick], goals=demos.goals[pick],
            tree_key="ipt-held-out", tree_nodes=len(demos.starts),
        )  # fmt: skip
        return Validator(context.task, context.sim, starts)(policy, 0)["mean_return"]

    return score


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
        demos = demonstrations(context, self.beta, self.window)
        norm_steps = observe_rollouts(context)
        cloning = clone(context.net.actor, demos.observations, demos.labels,
                        epochs=context.budget.bc_epochs, seed=context.seed, states=demos.states,
                        closed_loop=closed_loop_return(context, demos))  # fmt: skip
        # The critic is pre-trained to keep PPO's first updates from washing out the
        # imitation policy (paper, after Alg. 3); with the untrained actor kept there is
        # none to protect, and a critic pre-trained on its rollouts cost the main job 1.8 on
        # average over three seeds, 8.8 on seed 0 (docs/learning.md rows AE), so PPO starts
        # from the untrained critic as without IPT.
        if cloning["bc_epoch_kept"] > 0:
            critic = self._pretrain_critic(context)
        else:
            critic = {"critic_steps": 0, "critic_pretrained": False}
        return {
            # The untrained actor kept: the harness undoes the rollouts and the
            # normalisation they set, and PPO trains as rxr's does (ipt v6).
            KEPT_NOTHING: cloning["bc_epoch_kept"] == 0,
            "pairs": len(demos.observations),
            "states": len(demos.starts),
            "distinct_observations": len({o.tobytes() for o in demos.observations}),
            "norm_steps": norm_steps,
            **cloning,
            "bc_mse_floor": label_spread(demos.observations, demos.labels),
            **critic,
            **demos.source,
        }

    def _pretrain_critic(self, context: PretrainContext) -> dict[str, float]:
        """Alg. 3, value pre-training: collect rollouts of the imitation policy, then regress
        the critic on their returns. The returns are lambda = 1 (Monte Carlo) returns over
        each copy's whole collected trajectory, so the targets are fixed and the regression
        is well posed; the steps of each copy's last episode, which collection cuts and only
        the untrained critic could bootstrap, are left out (ipt v5: returns computed batch by
        batch were cut every 64 steps, and an imitation policy that holds the object, whose
        episodes outlast a batch, left every target a partial sum the critic could not
        predict from the state). One copy in five is held out: the critic kept is the one of
        the epoch with the lowest value loss there (epoch 0: the critic as it started; ipt
        v5), so the regression stops before it memorises the few episodes it saw."""
        env, net = context.env, context.net
        frames = env.batch.n * 64
        iterations = max(2, math.ceil(context.budget.critic_steps / frames))
        collector = net.collector(env, frames, iterations * frames)
        fixed = PPOConfig(**{**asdict(context.config), "lmbda": 1.0})
        batches = []
        bar = Progress(iterations * frames, "IPT critic rollouts", "step", enabled=context.progress)
        try:
            for batch in collector:
                batches.append(batch)
                bar.update(frames)
        finally:
            bar.close()
            collector.shutdown()
        whole = value_targets(torch.cat(batches, dim=1), net, fixed)  # [copies, steps]
        obs, target = whole.get("critic_observation"), whole.get("value_target")
        done = whole.get(("next", "done")).squeeze(-1)
        steps = torch.arange(done.shape[1], device=done.device)
        last_end = torch.where(done, steps, torch.full_like(steps, -1)).max(dim=1).values
        finished = steps[None, :] <= last_end[:, None]  # [copies, steps]
        held = (torch.arange(env.batch.n, device=obs.device) % 5 == 0)[:, None] & finished
        train = ~held & finished
        train_obs, train_target = obs[train], target[train].reshape(-1, 1)
        test_obs, test_target = obs[held], target[held].reshape(-1, 1)
        critic = net.critic
        critic.norm.update(train_obs)
        before = squared_error(critic, test_obs, test_target)
        best = BestEpoch(critic.net, -before)

        def keep_best(epoch: int) -> None:
            best.offer(epoch, -squared_error(critic, test_obs, test_target))

        fit(critic, critic.net.parameters(), train_obs, train_target, epochs=CRITIC_EPOCHS,
            batch=CRITIC_BATCH, learning_rate=CRITIC_LEARNING_RATE, seed=context.seed,
            after_epoch=keep_best)  # fmt: skip
        best.restore()
        return {
            "critic_pretrained": True,
            "critic_steps": iterations * frames,
            "critic_targets": int(finished.sum()),
            "critic_loss_before": before,
            "critic_loss_after": squared_error(critic, test_obs, test_target),
            "critic_epoch_kept": best.epoch,
        }
