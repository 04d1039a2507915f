import sys

from pgmarl_sumo.cli.main import main

sys.exit(main())
