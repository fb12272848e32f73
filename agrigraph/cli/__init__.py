"""The ``agrigraph`` command line: a registry that domain packages add their commands to."""

from agrigraph.cli.registry import Commands, print_json, progress

__all__ = ["Commands", "print_json", "progress"]
