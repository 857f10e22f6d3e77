"""A rigid-body reference on pymunk: frictional discs poured under gravity, undermined from the floor."""
