"""Development scripts of omnihelm (benchmarks, drift studies): not part of the installed library.

Run from the project root as ``python -m tools.NAME --help``.
"""
