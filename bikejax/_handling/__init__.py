"""The rider model of Hess, Moore and Hubbard and its handling quality metric (Moore et al. 2016)."""
