"""`python -m warehouse.cli`: the same as the `warehouse` command."""

import sys

from warehouse.cli import main

sys.exit(main())
