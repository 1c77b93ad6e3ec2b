"""Solvers from outside the package: a program described in a TOML file (the command adapter,
:mod:`.adapter`), run on the documented JSON input (:mod:`.contract`); results computed elsewhere
turned into a run directory (:mod:`.imported`); and PySPH, the first outside solver
(``pysph_app.py`` with its description ``pysph.toml``). The contract is docs/outside-solvers.md.
"""
