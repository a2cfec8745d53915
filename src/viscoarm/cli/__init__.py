"""Command-line interface (``viscoarm ...``)."""
