"""Grid kernels: the fixed background grid and its index maps (`grid`), GIMP and linear shape
functions (`shape`), particle-grid transfers (`transfer`), the fused small reductions they are
written with (`fusion`), array shape aliases (`types`) and the pytree helpers (`pytree`)."""
