import sys

from lhl_mujoco.cli import main

sys.exit(main())
