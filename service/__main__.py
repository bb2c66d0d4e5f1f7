"""``python -m service ...`` is ``centaurob ...`` (handy where the console script is not on PATH)."""

import sys

from planner.cli import main

sys.exit(main())
