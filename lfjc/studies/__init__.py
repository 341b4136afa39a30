"""The studies layer (docs/architecture.md)."""
