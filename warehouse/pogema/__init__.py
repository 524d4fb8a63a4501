"""The POGEMA bridge: the project's planners on POGEMA's lifelong MAPF benchmark, in POGEMA's own env.

`venv` builds POGEMA 1.3.0's own virtual environment, `child` is the script
that runs there and owns the POGEMA env, `bridge` drives it from this
process (one instance, checked every step), `published` reads the published
per-instance results kept in ``data/``, and `cli` is the
``warehouse benchmark pogema`` command (``python -m warehouse.pogema``).
"""
