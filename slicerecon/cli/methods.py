"""``slicerecon methods``: the reconstruction methods of the registry, one line each."""

from __future__ import annotations

import argparse

from .common import EXIT_OK

__all__ = ["add_parser", "run"]


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``methods`` subparser to an ``argparse`` subparsers object and return it."""
    p = subparsers.add_parser("methods", prog="slicerecon methods",
                              help="list the reconstruction methods",
                              description="List the reconstruction methods.")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Print each method of :data:`slicerecon.reconstruct.METHODS`: name, kind, summary,
    the default marked; returns the exit code (0)."""
    from ..reconstruct import DEFAULT_METHOD, METHODS

    width = max(len(n) for n in METHODS)
    for name, spec in METHODS.items():
        mark = " (default)" if name == DEFAULT_METHOD else ""
        print(f"{name:<{width}}  {spec.kind:<10}  {spec.summary}{mark}")
    return EXIT_OK
