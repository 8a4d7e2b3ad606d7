"""Plant builders: one module per kind of plant, registered by name.

A plant is one TOML file in the repository's ``plants/`` folder (``[plant].name`` and
``[plant].builder``) plus the builder module here that turns it into a
:class:`~benchmark.plant.Plant`. A builder is a function
``build(spec, data_dir=None, *, own_model=False) -> Plant`` decorated with
:func:`benchmark.registry.register_plant_builder`; every module of this package is
imported on first use, so adding a plant is one module (or none, when an existing
builder fits) plus one TOML file.

Builders here:

``gipsa``       the GIPSA active suspension (official files or the project's own model)
``rigid_body``  a rigid-body stage: double integrator with flexible modes, PD(+lead) controller
"""
