"""`python3 -m camchain ...` is the `camchain` command."""

import sys

from camchain.cli.main import main

sys.exit(main())
