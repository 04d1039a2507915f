"""Pure allocation and routing algorithms over numpy/scipy inputs.

Nothing here imports the rest of the project: every function takes cost matrices
or CSR graphs and returns arrays. Import the module you need (``assignment``,
``routing``, ``bounds``, ``cbs``, ``prioritized``); this package loads none of them.
"""
