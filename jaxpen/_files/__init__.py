"""Files: atomic writes, JSON documents, output folders published whole, the figures'
look."""
