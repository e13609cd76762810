"""``python -m vtgrasp_cli``: the same as the ``vtgrasp`` command."""

import sys

from vtgrasp_cli.app import main

sys.exit(main())
