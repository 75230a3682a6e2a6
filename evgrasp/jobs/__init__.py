"""The commands' jobs: what each ``evgrasp`` subcommand does once its arguments are parsed.

One module per command (``demo``, ``detect``, ``run``, ...); the CLI (:mod:`evgrasp.cli`)
parses, a job computes and reports.
"""
