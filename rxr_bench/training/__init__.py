"""The trainer stage: PPO (:mod:`.ppo`), its hyper-parameters in one place
(:mod:`.ppo_config`, torch-free), reading checkpoints (:mod:`.checkpoints`) and validation
on held-out states that picks the weights a run is evaluated with (:mod:`.validation`).

Importing the package imports nothing heavy: torch loads with :mod:`.ppo`.
"""
