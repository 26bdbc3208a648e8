"""`python -m scenario_suite.cli ...`: how the simulator starts an agent process."""
import sys

from scenario_suite.cli import main

sys.exit(main())
