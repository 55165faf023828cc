"""The emulated volunteer and devices behind ``fesrl emulate``, in one place.

- ``stimulator``: a RehaStim 1 / 2 emulator speaking ScienceMode 1 / 2 on a pty (its channel output is what a test
  asserts on).
- ``imu`` and ``imu_server``: the BNO055 register map of two IMUs on one arm, served on ptys or sockets.
- ``person``: what the emulated person feels of a channel's output (a preset ``person``, its imperfections).
- ``command``: ``fesrl emulate``: wires those to a simulated arm in real time.
"""
