"""The problem description: scenes (geometry, materials, loads, walls, drainage, sensors), their
validation, TOML scene files and the built-in reference scenes.  Nothing here holds grid arrays:
`jmpm.discretisation` turns a `Scene` into them."""
