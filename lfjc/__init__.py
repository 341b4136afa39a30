"""Adaptive Generalized Dynamic Inversion for the Quanser Linear Flexible Joint Cart.

The pipeline reads like its data flow::

    configs/*.toml -> lfjc.core.config -> lfjc.model (plant) -> lfjc.derive (control laws)
      -> lfjc.sim.simulate (verify) -> lfjc.codegen -> generated_c/ -> firmware_harness/
"""

__version__ = "0.1.0"
