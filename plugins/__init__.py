"""The built-in plugins of rxr-bench, installed as the ``rxr_bench_plugins`` package.

Each subpackage is one entry point in the ``rxr_bench`` group (see pyproject.toml), loaded by
the core exactly as a third-party plugin would be. Registration modules stay import-light:
factories are ``"module:attribute"`` strings, so listing plugins imports no physics engine.
"""
