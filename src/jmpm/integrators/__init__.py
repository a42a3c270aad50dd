"""Time integrators: the explicit Newmark step with implicit pressure (`explicit`), the implicit
Newton step (`implicit`), and the table that picks one and bounds its time step (`table`)."""
