"""Sub-commands of ``graspling``: one module each, exposing ``register(subparsers)``.

A module registers its parser with ``subparsers.add_parser(...)`` and sets
``handler=`` through ``set_defaults``; see :mod:`graspling.evaluation.cli`.
"""
