"""The benchmarks: each writes a record (JSON) that a page writer turns into a table of docs/; run with
``python -m tools.benchmarks.NAME``."""
