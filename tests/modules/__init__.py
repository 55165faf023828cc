"""Tests of one module or package at a time, in process: physiology, codecs, the gate, PID and SAC maths, configs,
the plant against fakes on an injected clock. Mirrors ``fesrl/``."""
