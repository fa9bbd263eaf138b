"""Drops simulated by a real DEM engine, LAMMPS (the `dem` extra: ``pip install
'jaxpen[dem]'``): a bed of settled Hertz-Mindlin grains (`make_bed`, saved as a
`Bed` for any number of drops) and a sphere dropped into it (`drop`), whose
trajectory comes back in the format of `jaxpen.load_trajectories`. Each run's
LAMMPS input deck is written beside its output, to be rerun with ``lmp -in``."""

from ._dem.lammps import Bed, Grains, drop, lmp_command, make_bed

__all__ = ["Grains", "Bed", "make_bed", "drop", "lmp_command"]
