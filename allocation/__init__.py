"""Pure allocation and routing algorithms over numpy/scipy inputs.

Nothing here imports :mod:`pgmarl_sumo` or :mod:`analysis`: every function
takes cost matrices or CSR graphs and returns arrays.
"""

from allocation.assignment import ALLOCATORS, greedy_nearest, hungarian
from allocation.cbs import MAPFResult, conflict_based_search
from allocation.routing import distances_to, next_hops

__all__ = ["ALLOCATORS", "MAPFResult", "conflict_based_search", "distances_to", "greedy_nearest",
           "hungarian", "next_hops"]
