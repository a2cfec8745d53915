"""Report: the reproduce study's results.json, figures and self-contained report.html."""
