"""One entry point per figure of the paper: ``python -m studies.<name> [--quick] [--out DIR] [--from DATA]``."""
