"""The C harness, the STM32F4 board and the Quanser rig."""
