"""Tests of the parts together, on the real components: MuJoCo episodes, the ``fesrl`` command in subprocesses, the
stimulator and IMU emulators over pseudo-terminals, MCAP files, the live view over WebSocket, SLURM."""
