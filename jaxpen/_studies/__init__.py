"""Studies on fits: model comparison, experiment planning and its Fisher information."""
