"""A fit and its views: `fit`, `FitResult`, fit.json, prediction, the report, the
figures, the bootstrap, profile intervals, the stepwise fit, the posterior."""
