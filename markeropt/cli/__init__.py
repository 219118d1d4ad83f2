"""The ``markeropt`` command line, one module per command."""
from markeropt.cli.main import main

__all__ = ["main"]
