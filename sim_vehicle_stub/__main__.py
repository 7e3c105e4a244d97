"""`python -m sim_vehicle_stub`: the same as the `sim_vehicle_stub` command."""

import sys

from sim_vehicle_stub.cli import main

sys.exit(main())
