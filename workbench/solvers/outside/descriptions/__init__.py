"""Solver description files shipped with the workbench (the command adapter reads every *.toml here) and the
programs they run: PySPH (pysph.toml, pysph_app.py). The programs are run as outside programs, never imported."""
