"""The NSB tasks: each states its dimension, value, Jacobian and desired rate."""
