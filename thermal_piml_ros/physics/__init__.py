"""
Physics: the thermal network and its solvers.

Conduction stencil, thermal network, explicit FD solver, resampling, the embedded
model (:class:`~thermal_piml_ros.physics.embedded_model.PhysicsSolver`) and batched
solves.
"""
