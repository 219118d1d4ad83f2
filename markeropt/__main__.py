"""``python -m markeropt`` runs the command line."""
import sys

try:
    from markeropt.cli.main import main
except KeyboardInterrupt:  # Ctrl-C while the package loads: nothing has started, nothing to keep
    sys.exit(130)

sys.exit(main())
