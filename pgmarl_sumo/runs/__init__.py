"""Orchestration: the executor and its backends, atomic outputs, the paper, ablation, SUMO runs, sweeps.

The only room that uses both worlds (it trains grid policies for SUMO runs); the CLI sits above it.
"""
