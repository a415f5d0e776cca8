"""Subcommands of ``hri-env``; each module has ``add_arguments`` and ``run``."""
