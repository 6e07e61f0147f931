"""``python -m pipeline``: the leafcube command line."""

import sys

from pipeline.cli import main

sys.exit(main())
