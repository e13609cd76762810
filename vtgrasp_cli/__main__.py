"""``python -m vtgrasp_cli``: the same as the ``vtgrasp`` command."""

import sys

from vtgrasp_cli.entry import main

sys.exit(main())
