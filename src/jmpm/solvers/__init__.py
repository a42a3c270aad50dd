"""Linear solvers: the pressure Schur system and its conjugate gradients (`pressure`) and the
geometric multigrid that preconditions it (`multigrid`)."""
