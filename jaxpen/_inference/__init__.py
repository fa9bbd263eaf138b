"""The fit's machinery: the prepared data set and its compiled kernel, the optimisers,
the covariance and warnings, the parameter layout, the log posterior, its sampler
and diagnostics."""
