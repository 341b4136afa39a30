"""Logs and figures, io layer (docs/architecture.md)."""
