"""Constitutive laws of the soil skeleton: the law interface and the particle update
(`jmpm.laws.base`), small-strain elastic kinematics (`jmpm.laws.kinematics`), Mohr-Coulomb
(`jmpm.laws.mohr_coulomb`) and Modified Cam-Clay (`jmpm.laws.cam_clay`)."""
