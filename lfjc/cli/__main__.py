"""``python -m lfjc.cli``: the ``lfjc`` program."""

import sys

from lfjc.cli import console_main

sys.exit(console_main())
