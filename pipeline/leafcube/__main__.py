"""``python -m leafcube``: the leafcube command line."""

import sys

from leafcube.cli import main

sys.exit(main())
