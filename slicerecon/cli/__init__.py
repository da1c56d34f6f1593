"""The command line: ``slicerecon`` and its subcommands (a leaf: nothing in the package imports it)."""

from .app import main

__all__ = ["main"]
