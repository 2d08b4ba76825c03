"""`python -m mjx_sidewind.cli COMMAND ...`, the same as `mjx-sidewind COMMAND ...`."""

import sys

from mjx_sidewind.cli import main

sys.exit(main())
