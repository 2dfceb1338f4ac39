"""``python -m hubo_arm`` runs the command line."""

import sys

from hubo_arm.cli import main

sys.exit(main())
