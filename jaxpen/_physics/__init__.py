"""The model: the diffrax solve, the Lambert-W closed form, spin laws, the scaling,
float64."""
