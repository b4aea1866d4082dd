"""Steady turns of the nonlinear bicycle: the turns, their eigenvalues, the region of stable turns."""
