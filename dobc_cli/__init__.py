"""dobc: disturbance-observer-based state-feedback control (DOBC) of quadrotors.

The library is importable without the CLI; its modules import heavy dependencies (scipy, control,
matplotlib, numba, h5py) only where they are needed, so that ``dobc --help`` stays fast.
"""

__version__ = "0.1.0"
