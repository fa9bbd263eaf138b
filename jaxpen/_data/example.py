"""The example data set shipped inside the package: its path, loaded, and the value
its fit holds fixed."""

import atexit
import contextlib
import functools
import importlib.resources
from pathlib import Path

from .csvfile import load_csv
from .drops import Dataset

EXAMPLE_CSV = "spinning_sphere_reconstructed.csv"
EXAMPLE_FIXED: dict[str, float] = {"Kv[dem]": 0.68}
"""The parameter values a fit of the shipped example holds fixed: {name: value}.

The example's DEM group has one drop height: its omega = 0 depth fixes one
combination of Kv and Kz0 only, so ``Kv[dem]`` (dimensionless) is held at the DEM
calibration the paper quotes, 0.68 (Carvalho et al. 2023, Fig. 5 caption), and
``Kz0[dem]`` is fitted: ``jaxpen.fit(jaxpen.load_example(), fix=jaxpen.EXAMPLE_FIXED)``.
"""
# temporary copies that as_file makes of a zipped package's file, removed at exit
_extracted = contextlib.ExitStack()
atexit.register(_extracted.close)


@functools.cache
def example_path() -> Path:
    """Path of the shipped example data set.

    A CSV in the format and SI units of `jaxpen.load_csv`: drops reconstructed from
    the conditions and fitted laws of Carvalho et al., not measurements (see
    data/README.md in the repository). It ships inside the package (in a clone,
    jaxpen/ holds a link to data/), so an installed wheel has it too; from a zipped
    package the path is that of a temporary copy, removed at exit.

    Returns:
        The `pathlib.Path` of the file.
    """
    resource = importlib.resources.files("jaxpen") / EXAMPLE_CSV
    # as_file is the identity for a package on disk; for one in a zip it extracts
    # a copy, kept until exit so the returned path stays valid
    return _extracted.enter_context(importlib.resources.as_file(resource))


def load_example() -> Dataset:
    """The shipped example data set, loaded by `load_csv`.

    Drops in two groups, ``experiment`` and ``dem``, reconstructed from the
    conditions and fitted laws of Carvalho et al. (the file:
    `jaxpen.model.example_path`). Its fit holds `EXAMPLE_FIXED` fixed.

    Returns:
        The validated `Dataset`, its `lines` the file lines of the rows.
    """
    return load_csv(example_path())
