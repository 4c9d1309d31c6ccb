"""rxr-bench: a plugin-based benchmark suite for exploration in dexterous in-hand manipulation.

The core package defines interfaces (hook specs and component specs) and orchestration; it
imports no physics engine. Every simulator, reset source, pretraining scheme, hardware target,
task, object, method and evaluation protocol comes from a plugin found through the
``rxr_bench`` entry-point group, the built-in ones included.
"""

from rxr_bench.hookspecs import hookimpl

__version__ = "0.1.0"

SUITE_VERSION = "0.3"
"""Version of the benchmark as a whole. Bumped whenever a shared definition changes what it
computes; results from different suite versions never share a leaderboard cell.

0.3: the shared trainer's defaults changed what every trained method computes: a pose
penalty about the start grasp (``PPOConfig.pose_penalty``), the finger-symmetric actor and
an initial action std of 0.1.

0.2: the shared trainer changed what every trained method computes: the actor starts from
holding still (``PPOConfig.actor_output_gain``)."""

__all__ = ["SUITE_VERSION", "__version__", "hookimpl"]


def _register_official_envs() -> None:
    """Make ``gymnasium.make("rxr_bench/Gait-U-v0")`` work after ``import rxr_bench``."""
    from rxr_bench.envs import OFFICIAL_OBJECTS, OFFICIAL_TASKS, register_gymnasium_envs

    register_gymnasium_envs(OFFICIAL_TASKS, OFFICIAL_OBJECTS)


_register_official_envs()
