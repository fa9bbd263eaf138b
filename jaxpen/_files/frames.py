"""pandas DataFrames of results (`to_dataframe`), with pandas optional."""


def dataframe(columns, index=None):
    """A `pandas.DataFrame` of {column: 1-D array}, or an ImportError naming the
    extra that installs pandas."""
    try:
        import pandas
    except ImportError:
        raise ImportError("to_dataframe needs pandas: pip install 'jaxpen[pandas]' (or pip install pandas)") from None
    return pandas.DataFrame(columns, index=index)
