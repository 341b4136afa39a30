"""The C harness, the board and the rig, io layer (docs/architecture.md)."""
