"""Orchestrator, parameter files, bags and the `fish` command line."""
