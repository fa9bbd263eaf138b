"""DEM drops: granular beds and impacts simulated by a DEM engine (LAMMPS)."""
