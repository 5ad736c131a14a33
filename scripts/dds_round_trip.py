#!/usr/bin/env python3
"""The floor of a lockstep cycle from a checkout: ``ipc_bringup.dds_round_trip``."""

import sys

from ipc_bringup.dds_round_trip import main

if __name__ == "__main__":
    sys.exit(main())
