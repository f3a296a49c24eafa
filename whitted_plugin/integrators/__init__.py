"""The Whitted integrator and the pieces it is made of."""
