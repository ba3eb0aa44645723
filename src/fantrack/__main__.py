"""``python -m fantrack``: the command line."""
import sys

from fantrack.cli import main

sys.exit(main())
