"""Compiled per-tick functions: numba's ``njit`` with its disk cache, and state layouts.

This package sits at the bottom of the import graph, so the module that defines a per-tick
operation (the controller, the admittance model, the sprint task, the plant, the subject)
holds its compiled function itself, and the readable class beside it is a named view over
the same state: each operation exists once. Importing this package does not load numba
(:mod:`.cache` is read by the command line before any worker starts).
"""
