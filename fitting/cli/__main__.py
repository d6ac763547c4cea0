"""``python -m fitting.cli``: the ``granfric`` command."""

import sys

from . import main

sys.exit(main())
