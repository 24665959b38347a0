"""Subcommands of ``antenna-es``: one module each, found by ``antenna_es.cli``."""
