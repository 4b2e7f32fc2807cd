"""``python -m agents`` is ``fourws``."""

import sys

from agents.cli import main

sys.exit(main())
