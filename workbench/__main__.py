"""``python -m workbench ...``: the ``workbench`` console script (:func:`workbench.commands.main`)."""

import sys

from workbench.commands import main

if __name__ == "__main__":
    sys.exit(main())
