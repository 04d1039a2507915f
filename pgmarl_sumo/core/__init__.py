"""What both worlds share: the Topology, closures, potentials, the observation, the Q-table.

Nothing here imports :mod:`pgmarl_sumo.grid`, :mod:`pgmarl_sumo.sumo`, the runs or the CLI.
"""
