"""The simulation layer (docs/architecture.md)."""
