"""pilco: learn controllers for unknown dynamic systems the way the PILCO framework does.

Heavy dependencies (JAX, h5py, matplotlib) are imported by the submodules that need them, so that
``import pilco_cli`` and ``pilco --help`` stay fast.
"""

__version__ = "0.1.0"
