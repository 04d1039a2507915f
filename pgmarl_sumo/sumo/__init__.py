"""SUMO side of pgmarl-sumo: the network adapter (:mod:`pgmarl_sumo.sumo.adapter`).

Kept light on purpose: nothing here imports libsumo or reads ``SUMO_HOME``;
import the submodules you need.
"""
