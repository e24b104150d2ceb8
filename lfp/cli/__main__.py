"""``python -m lfp.cli``: the ``lfp`` command."""

import sys

from lfp.cli import main

if __name__ == "__main__":
    sys.exit(main())
