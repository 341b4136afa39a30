"""The base layer (docs/architecture.md)."""
