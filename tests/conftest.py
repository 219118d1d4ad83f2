"""Test-session defaults, so that README's plain ``python -m pytest -q`` is the whole CI command."""
import os

os.environ.setdefault("MPLBACKEND", "Agg")  # figures are written to files, never shown
