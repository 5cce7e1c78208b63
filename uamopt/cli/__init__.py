"""The ``uamopt`` command line (typer): :data:`app` and the entry point :func:`main`."""

from uamopt.cli.app import app, main

__all__ = ["app", "main"]
