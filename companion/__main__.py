"""``python -m companion``: the landing daemon (same as the ``companion`` script)."""

import sys

from companion.cli import main

sys.exit(main())
