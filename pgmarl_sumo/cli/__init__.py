"""``pgmarl-sumo``: one module per command, each a thin layer over the Python API.

:func:`pgmarl_sumo.cli.main.main` is the entry point; options come from the config
dataclasses (:mod:`pgmarl_sumo.cli.options`), so defaults and help have one home.
"""
