"""The reference and excitation signals (CasADi Functions)."""
