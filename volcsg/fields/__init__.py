"""Fields fitted to data and maps of space: the multi-level compactly supported RBF
field and the global spline (:mod:`.rbf`), their numba kernels with numpy references
(:mod:`.kernels`), the volume-spline space map of the paper's section 2
(:mod:`.spacemap`), and point-cloud helpers (:mod:`.points`).  Importing this package
loads numba."""
