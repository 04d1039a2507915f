"""The paper's grid world: maps, the discrete fleet env, its strategies, planners and kernels.

Imports only :mod:`pgmarl_sumo.core` and the allocation algorithms, never :mod:`pgmarl_sumo.sumo`.
"""
