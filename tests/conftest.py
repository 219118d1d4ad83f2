"""Test-session defaults, so that README's plain ``python -m pytest -q -n auto`` is the whole CI command."""
import os

os.environ.setdefault("MPLBACKEND", "Agg")  # figures are written to files, never shown
