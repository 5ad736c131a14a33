#!/usr/bin/env python3
"""The launcher of the node graph from a checkout: ``ipc_bringup.cli`` (see ``--help``)."""

import sys

from ipc_bringup.cli import main

if __name__ == "__main__":
    sys.exit(main())
