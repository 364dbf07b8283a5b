"""`python -m pushbot.cli` (e.g. under torchrun)."""

import sys

from pushbot.cli import main

sys.exit(main())
