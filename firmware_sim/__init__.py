"""Emulated hardware of the thesis robot: ESPino firmware, I2C bus, MD25, EMG30 motors, body,
and the LifeCam + reacTIVision camera (see firmware_sim/README.md)."""
