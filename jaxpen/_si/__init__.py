"""Prediction in SI units and inverse design: `penetration`, `design_height`,
`design_spin`."""
