"""Tools of the chil project, not installed with it: the page writers that write the tables and pages of docs/
from their records (``tools.pages``) and the benchmarks that write those records (``tools.benchmarks``).

Run them from the repository root: ``python -m tools.pages.write_tables --check``,
``python -m tools.benchmarks.scaling --help``.
"""
