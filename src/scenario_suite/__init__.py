"""Suites, the batch runner, regression checks, reports, monitoring and the `lego-drive` CLI."""
