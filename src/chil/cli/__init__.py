"""Command-line interface (``chil``).

One module per group of commands (``chip_cmds``, ``plan_cmds``, ``drift_cmds``, ``reproduce_cmds`` ...), each
listing what it adds in ``COMMANDS``; :mod:`chil.cli.main` registers them by plain imports. Options that mean
the same thing on several commands are declared once in :mod:`chil.cli.common` (``chip_options``,
``bench_options``, ``plan_option``, ``model_option``, ``param_option``, ``stop_rule_options`` ...). The click
declarations that remain look alike on purpose: each is one command's own documented option (its default,
range and help differ), so the duplicate finder pairs them by shape; what they share as logic (value types,
record folders, the report) lives once, in :mod:`chil.cli.values`, :mod:`chil.run_folder` and
:mod:`chil.cli.chips`.
"""
