"""``python -m lfp_baxter.lfp.app.cli``: the ``lfp`` command."""

import sys

from lfp_baxter.lfp.app.cli import main

if __name__ == "__main__":
    sys.exit(main())
