"""The reference and excitation signals, model layer (docs/architecture.md)."""
