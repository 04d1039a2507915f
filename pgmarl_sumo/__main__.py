import sys

from pgmarl_sumo.cli import main

sys.exit(main())
