"""Hot loops compiled with numba, each held equal to a plain numpy reference by the tests.

Nothing in the foundation needs one yet: sampling, meshing and validation are
vectorised numpy, scikit-image, OpenVDB and manifold3d.  The first kernel will be
the compactly supported RBF evaluation on the narrow band, which streams over
neighbours and does not build a pair list.
"""
