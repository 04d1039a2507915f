"""The SUMO world: the network adapter, the simulator seam, controllers, episodes and the SUMO env.

Imports only :mod:`pgmarl_sumo.core` and the allocation algorithms, never :mod:`pgmarl_sumo.grid`.
"""
