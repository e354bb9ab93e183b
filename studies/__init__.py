"""One entry point per figure of the paper.

Each is ``python -m studies.<name> [--quick] [--out DIR] [--from DATA]``.
"""
