"""``python -m markeropt`` runs the command line."""
import sys

from markeropt.cli.main import main

sys.exit(main())
