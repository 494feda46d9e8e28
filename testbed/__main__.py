"""``python -m testbed`` is the ``testbed`` command."""

import sys

from testbed.cli.main import main

sys.exit(main())
