"""Time integrators: the explicit Newmark step with implicit pressure (`explicit`), the implicit
Newton step (`implicit`), and the integrator values a scene takes, `jmpm.Explicit` and
`jmpm.Implicit`, with the stability table that bounds the explicit step (`table`), and the step and
start state of either (`step`)."""
