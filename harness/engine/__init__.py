"""The co-simulation engine: FMUs by variable name (fmu.py), the master that couples them
loosely or strongly and solves algebraic loops (master.py), its per-step FMI calls in C
(_fmi_calls.c), and the clock of communication points. It knows nothing of the arm."""
