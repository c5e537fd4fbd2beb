"""Restoring the missing part of a damaged solid (the paper's subject).

:func:`restore` (:mod:`.api`) runs the named steps; the paper's concepts each have one
home: rims and control points ``q`` (:mod:`.rims`), a stretching step with its
destinations ``d``, displacement ``h = q - d``, gluing spots and bending energy
(:mod:`.stretch`), the optimisers (:mod:`.optimizers`), the multi-step blend
(:mod:`.blend`), the graft into the damaged solid (:mod:`.graft`), the user-facing
measures (:mod:`.measures`), the hemisphere test (:mod:`.sections`) and hole filling of
meshes and height maps (:mod:`.fill`).  The drill is a primitive
(:func:`volcsg.drill`).
"""
from .api import Restoration, restore
from .options import METHODS, RestoreOptions
from .report import RestorationReport, SectionsReport
from .sections import Rebuilt, from_sections

__all__ = ["METHODS", "RestoreOptions", "Restoration", "RestorationReport", "SectionsReport", "Rebuilt",
           "restore", "from_sections"]
