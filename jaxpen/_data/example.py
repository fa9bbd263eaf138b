"""The example data set shipped inside the package: its path, loaded, and the value
its fit holds fixed."""

import atexit
import contextlib
import functools
import importlib.resources

from .csvfile import load_csv

EXAMPLE_CSV = "spinning_sphere_reconstructed.csv"
# The example's DEM group has one drop height: its omega = 0 depth fixes one
# combination of Kv and Kz0 only, so Kv is held at the DEM calibration the paper
# quotes (Carvalho et al. 2023, Fig. 5 caption) and Kz0 is fitted.
EXAMPLE_FIXED = {"Kv[dem]": 0.68}
# temporary copies that as_file makes of a zipped package's file, removed at exit
_extracted = contextlib.ExitStack()
atexit.register(_extracted.close)


@functools.cache
def example_path():
    """Path (`pathlib.Path`) of the shipped example data set, a CSV in the format and
    SI units of the module docstring: drops reconstructed from the conditions and
    fitted laws of Carvalho et al., not measurements (see data/README.md in the
    repository). It ships inside the package (in a clone, jaxpen/ holds a link to
    data/), so an installed wheel has it too."""
    resource = importlib.resources.files("jaxpen") / EXAMPLE_CSV
    # as_file is the identity for a package on disk; for one in a zip it extracts
    # a copy, kept until exit so the returned path stays valid
    return _extracted.enter_context(importlib.resources.as_file(resource))


def load_example():
    """The shipped example data set (see `example_path`), loaded by `load_csv`."""
    return load_csv(example_path())
