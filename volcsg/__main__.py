"""``python -m volcsg``: the ``volcsg`` command (see :mod:`volcsg.cli`)."""
import sys

from volcsg_entry import main

if __name__ == "__main__":
    sys.exit(main())
