"""The data layer: drop data sets as CSV, loaded with validation, their
configuration ids, predictions written back, the shipped example.

One row per drop, SI units, a header row. Required columns:

    d      sphere diameter [m]            rho    sphere density [kg/m^3]
    rho_g  grain density [kg/m^3]         phi    packing fraction [1]
    h      drop height [m]                omega  spin relative to the bed [rad/s]
    delta  measured final depth [m]

Optional: ``group`` (text label, default "all"), ``sigma`` (depth uncertainty [m];
absent means equal weights), ``g`` (gravity [m/s^2], default 9.81). Any other column
is kept as text and written back by `write_predictions`.

`load_csv` reads a file, `Dataset.from_columns` takes columns in memory (a dict of
arrays, a DataFrame), both with the same checks, and both warn (`UnitWarning`) of
values valid but outside the plausible SI ranges of `PLAUSIBLE` (the table is in
`jaxpen._data.plausible`; a column in mm, cm, g/cm^3 or rpm, or two columns swapped),
keeping the messages in `Dataset.warnings`. `load_example` loads the shipped data.

The modules: `jaxpen._data.drops` (the `Dataset` type, its checks, configuration
ids), `jaxpen._data.csvfile` (reading and writing CSV files), `jaxpen._data.example`
(the shipped data), `jaxpen._data.values` (`DataError` and the checks of each value),
`jaxpen._data.plausible` (the plausible ranges).

numpy and the standard library only: loading a file never imports a solver.
"""
