"""Data sets: CSV files and columns read and checked, the plausible SI ranges, the
input-check table."""
