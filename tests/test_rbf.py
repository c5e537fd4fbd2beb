"""RBF fields: kernels equal their references, fits close holes, inside/outside signs."""
import pickle
import warnings

import numpy as np
import pytest
from scipy import sparse

import volcsg
from volcsg.fields import rbf
from volcsg.fields import kernels as csrbf
from volcsg.fields.kernels import KERNELS, CellTable
from volcsg.restoration.fill import surface_samples
from volcsg.shapes.base import box_corners


@pytest.fixture(scope="module")
def cloud():
    rng = np.random.default_rng(0)
    return rng.uniform(-1, 1, (4000, 3)), rng.normal(size=4000)


@pytest.mark.parametrize("kernel", sorted(KERNELS))
def test_numba_sum_equals_numpy_reference(cloud, kernel):
    c, w = cloud
    t = CellTable(c, w, 0.2)
    p = np.random.default_rng(1).uniform(-1.3, 1.3, (20000, 3))
    out = np.zeros(len(p))
    t.add_sum(p, out, KERNELS[kernel])
    assert np.allclose(out, csrbf.sum_reference(p, c, w, 0.2, kernel), atol=1e-12)


@pytest.mark.parametrize("kernel", sorted(KERNELS))
@pytest.mark.parametrize("n_points", [20000, 300])     # dense groups, and sparse ones that grow
def test_block_gathered_sum_equals_numpy_reference(cloud, kernel, n_points):
    c, w = cloud
    rho = 0.2
    table = CellTable(c, w, rho)
    p = np.random.default_rng(1).uniform(-1.3, 1.3, (n_points, 3))
    out = np.zeros(len(p))
    groups = {}
    csrbf.add_block_sum(table, p, out, KERNELS[kernel], groups)
    assert np.allclose(out, csrbf.sum_reference(p, c, w, rho, kernel), atol=1e-12)
    order, keys, q = groups["morton"]
    assert np.array_equal(np.sort(order), np.arange(n_points))
    assert np.all(np.diff(keys) >= 0)
    if n_points == 300:                                  # sparse points: groups grew past rho / 2
        assert q * 2.0 ** max(k for k in groups if k != "morton") > rho / 2


def test_numba_interval_equals_reference_and_bounds_values(cloud):
    c, w = cloud
    t = CellTable(c, w, 0.25)
    rng = np.random.default_rng(2)
    lo = rng.uniform(-1.2, 1.0, (300, 3))
    hi = lo + rng.uniform(0.0, 0.5, (300, 3))
    flo, fhi = np.zeros(300), np.zeros(300)
    t.add_interval(lo, hi, flo, fhi, 0)
    rlo, rhi = csrbf.interval_reference(lo, hi, c, w, 0.25, "wendland_c2")
    assert np.allclose(flo, rlo, atol=1e-12) and np.allclose(fhi, rhi, atol=1e-12)
    for i in range(0, 300, 30):
        p = rng.uniform(lo[i], hi[i], (500, 3))
        v = np.zeros(500)
        t.add_sum(p, v, 0)
        assert flo[i] <= v.min() + 1e-12 and v.max() <= fhi[i] + 1e-12


def test_interval_of_boxes_many_supports_wide_contains_the_per_term_bound(cloud):
    """Boxes over AGGREGATE_CELLS supports wide are bounded by coarse cells' weight
    sums: never tighter than the per-term bound (looser by the coarse cells that
    straddle the border), and exact where the box holds every centre whole."""
    c, w = cloud
    t = CellTable(c, w, 0.05)
    rng = np.random.default_rng(3)
    lo = rng.uniform(-1.5, 0.5, (40, 3))
    hi = lo + rng.uniform(0.5, 1.0, (40, 3))
    assert (hi - lo).max() + 0.1 > csrbf.AGGREGATE_CELLS * 0.05
    flo, fhi = np.zeros(40), np.zeros(40)
    t.add_interval(lo, hi, flo, fhi, 0)
    rlo, rhi = csrbf.interval_reference(lo, hi, c, w, 0.05, "wendland_c2")
    assert np.all(flo <= rlo + 1e-9) and np.all(fhi >= rhi - 1e-9)
    whole = np.zeros(1), np.zeros(1)
    t.add_interval(np.full((1, 3), -2.0), np.full((1, 3), 2.0), *whole, 0)
    assert np.isclose(whole[0][0], w[w < 0].sum()) and np.isclose(whole[1][0], w[w > 0].sum())


def test_numba_assembly_and_poisson_equal_references(cloud):
    c, _ = cloud
    t = CellTable(c, np.zeros(len(c)), 0.15)
    indptr, indices, data = csrbf.kernel_matrix(t, 0, 1e-6)
    a = sparse.csr_matrix((data, indices, indptr), shape=(len(c),) * 2)
    ref = rbf.assemble_reference(t.centers, 0.15, "wendland_c2", 1e-6)
    assert abs(a - ref).max() < 1e-14
    keep = csrbf.poisson_subsample(c, 0.1)
    assert np.array_equal(keep, csrbf.poisson_reference(c, 0.1))
    d, _ = __import__("scipy.spatial", fromlist=["cKDTree"]).cKDTree(c[keep]).query(c[keep], k=2)
    assert d[:, 1].min() >= 0.1


def _capped_sphere(n=6000, z_cut=0.6, seed=0):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v[v[:, 2] < z_cut]


def test_solver_residual_and_interpolation():
    p = _capped_sphere()
    f = rbf.fit(p, normals=p)
    for level in f.report["levels"]:
        assert level["relative_residual"] < 1e-5
    assert np.abs(f(p)).max() < 2e-3          # surface points (some thinned out by Poisson-disk)


def test_capped_sphere_fills_and_signs_hold_everywhere():
    p = _capped_sphere()
    f = rbf.fit(p, normals=p)
    rng = np.random.default_rng(3)
    d = rng.normal(size=(4000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    lo, hi = f.bounds
    assert np.all(f(d * rng.uniform(0, 0.9, (4000, 1))) > 0)        # inside, also under the cap
    far = rng.uniform(lo, hi, (20000, 3))
    far = far[np.linalg.norm(far, axis=1) > 1.1]
    assert np.all(f(far) < 0)                                          # outside, within the bounds
    m = volcsg.mesh(volcsg.sample(f, 0.04))
    rep = volcsg.validate(m)
    assert rep.ok and rep.genus == 0 and rep.components == 1
    r = np.linalg.norm(m.vertices, axis=1)
    cap = m.vertices[:, 2] / r > 0.65
    assert np.abs(r[~cap] - 1).max() < 0.02        # stated: within 2 % of the radius off the hole
    assert np.abs(r[cap] - 1).max() < 0.10         # and within 10 % inside the 1.6-wide hole


def test_torus_with_a_band_removed_keeps_genus_one():
    rng = np.random.default_rng(4)
    u, v = rng.uniform(0, 2 * np.pi, (2, 12000))
    R, r = 1.0, 0.35
    p = np.column_stack([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u), r * np.sin(v)])
    n = np.column_stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)])
    keep = np.abs(np.angle(np.exp(1j * u))) > np.radians(20)           # a 40-degree band cut away
    f = rbf.fit(p[keep], normals=n[keep])
    m = volcsg.mesh(volcsg.sample(f, 0.04))
    rep = volcsg.validate(m)
    assert rep.ok and rep.genus == 1
    rho = np.hypot(m.vertices[:, 0], m.vertices[:, 1])
    err = np.abs(np.hypot(rho - R, m.vertices[:, 2]) - r)
    band = np.abs(np.arctan2(m.vertices[:, 1], m.vertices[:, 0])) < np.radians(20)
    assert err[~band].max() < 0.02 and err[band].max() < 0.06


def test_normals_are_estimated_and_oriented_outward():
    p = surface_samples(volcsg.mesh(volcsg.sample(volcsg.ellipsoid((1, 0.6, 0.4)), 0.05)),
                                    3000)[0]
    n = rbf.estimate_normals(p)
    true = p / np.array([1, 0.36, 0.16])
    true /= np.linalg.norm(true, axis=1, keepdims=True)
    assert np.mean(np.einsum("ij,ij->i", n, true) > 0.9) > 0.98


def test_gap_too_wide_warning_fires():
    p = _capped_sphere(z_cut=0.2)
    with pytest.warns(rbf.GapWarning, match=r"gap of [\d.]+ in the points is too wide for the coarsest support radius [\d.]+ to bridge") as rec:
        f = rbf.fit(p, normals=p, support=0.1, levels=1)
    assert rec[0].filename == __file__                 # the warning points at fit()'s caller
    assert f"radius {0.1:.4g} to bridge" in str(rec[0].message) and f.report["gaps"][0] > 0.2
    with warnings.catch_warnings():
        warnings.simplefilter("error", rbf.GapWarning)
        rbf.fit(p, normals=p)                      # automatic levels bridge it


def test_fit_options_are_keyword_only_and_reported():
    p = _capped_sphere(n=500)
    with pytest.raises(TypeError):
        rbf.fit(p, p)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rbf.GapWarning)
        f = rbf.fit(p, normals=p, support=0.3, levels=2, kernel="wendland_c4")
    rep = f.report
    assert rep["method"] == "csrbf" and rep["kernel"] == "wendland_c4" and rep["points"] == len(p)
    assert rep["support"] == 0.3 and [lv["support"] for lv in rep["levels"]] == pytest.approx([0.6, 0.3])
    assert rep["beta"] == pytest.approx(0.6 / 5) and f.beta == rep["beta"]
    assert rep["constraints"] == sum(lv["centers"] for lv in rep["levels"]) == sum(lv.n for lv in f.levels)
    assert [lv.rho for lv in f.levels] == pytest.approx([0.6, 0.3])


def test_rbf_field_is_a_csg_component():
    p = _capped_sphere()
    f = rbf.fit(p, normals=p)
    part = f - volcsg.cylinder(0.3, 3.0)
    rep = volcsg.validate(volcsg.mesh(volcsg.sample(part, 0.05)))
    assert rep.ok and rep.genus == 1


def test_values_mode_interpolates_scattered_data():
    rng = np.random.default_rng(5)
    xy = rng.uniform(0, 1, (3000, 2))
    pts = np.column_stack([xy, np.zeros(len(xy))])
    val = np.sin(3 * xy[:, 0]) * np.cos(2 * xy[:, 1])
    f = rbf.fit(pts, values=val)
    q = np.column_stack([rng.uniform(0.1, 0.9, (500, 2)), np.zeros(500)])
    assert np.abs(f(q) - np.sin(3 * q[:, 0]) * np.cos(2 * q[:, 1])).max() < 0.02


def test_global_baseline_works_small_and_refuses_large():
    p = _capped_sphere(n=1500)
    g = rbf.fit(p, normals=p, method="global")
    assert g.lipschitz is not None and g.lipschitz > 0
    assert g([(0, 0, 0)])[0] > 0 and g([(0, 0, 1.5)])[0] < 0
    big = _capped_sphere(n=20000)
    with pytest.raises(rbf.FitError, match="refused above 12000 constraints: use method='csrbf'"):
        rbf.fit(big, normals=big, method="global")


def _global_constraints(n=400, seed=3):
    """A global spline's constraints: points on a capped sphere and off-surface points along
    their normals (+-0.05, values -+0.05), as ``fit(method="global")`` makes them."""
    p = _capped_sphere(n=n, seed=seed)
    return np.vstack([p, 0.95 * p, 1.05 * p]), np.concatenate([np.zeros(len(p)), np.full(len(p), 0.05),
                                                                np.full(len(p), -0.05)])


@pytest.mark.parametrize("cubic", [False, True])
def test_global_projected_solver_equals_lu(cubic):
    pts, vals = _global_constraints()
    info = {}
    w, poly, shift, scale = rbf._solve_global(pts, vals, cubic, info)
    assert info["solver"].startswith("projected cholesky (" + ("float64" if cubic else "float32"))
    w0, poly0, shift0, scale0 = rbf._solve_global_lu(pts, vals, cubic)
    assert np.array_equal(shift, shift0) and np.array_equal(scale, scale0)
    q = np.random.default_rng(4).uniform(-1.2, 1.2, (3000, 3))
    f = csrbf.global_sum(q, pts, w, cubic, shift, scale, poly)
    f0 = csrbf.global_sum(q, pts, w0, cubic, shift0, scale0, poly0)
    assert np.abs(f - f0).max() <= 1e-9 * np.abs(f0).max()
    # the weights agree to the system's condition (2e5 for r, 2e9 for r^3) times eps
    assert np.abs(w - w0).max() <= (1e-7 if cubic else 1e-9) * np.abs(w0).max()
    # the side conditions P^T w = 0 and interpolation hold
    assert np.abs(w.sum()) < 1e-9 * np.abs(w).sum() and np.abs(w @ pts).max() < 1e-9 * np.abs(w).sum()
    assert np.abs(csrbf.global_sum(pts, pts, w, cubic, shift, scale, poly) - vals).max() < 1e-9


def test_global_solver_in_double_and_lu_fallbacks(monkeypatch):
    pts, vals = _global_constraints(n=200)
    w0, poly0, _, _ = rbf._solve_global_lu(pts, vals, False)
    real = rbf._solve_projected
    monkeypatch.setattr(rbf, "_solve_projected", lambda *a: None if a[-1] == np.float32 else real(*a))
    info = {}
    w, poly, _, _ = rbf._solve_global(pts, vals, False, info)      # single precision "fails": double
    assert info["solver"] == "projected cholesky (float64) + pcg"
    assert np.abs(w - w0).max() <= 1e-9 * np.abs(w0).max() and np.abs(poly - poly0).max() < 1e-9
    monkeypatch.setattr(rbf, "_solve_projected", lambda *a: None)
    info = {}
    w, poly, _, _ = rbf._solve_global(pts, vals, False, info)      # both fail: the LU
    assert info["solver"] == "lu (dgesv)" and np.array_equal(w, w0)
    plane = np.column_stack([np.random.default_rng(5).uniform(-1, 1, (60, 2)), np.zeros(60)])
    with pytest.raises(rbf.FitError, match="singular"):               # P rank deficient: the LU says so
        rbf._solve_global(plane, np.ones(60), False)


@pytest.mark.parametrize("cubic", [False, True])
def test_global_kernels_equal_numpy(cubic):
    pts, _ = _global_constraints(n=150)
    n = len(pts)
    r = np.linalg.norm(pts[:, None] - pts[None], axis=2)
    a = r ** 3 if cubic else -r
    x = np.random.default_rng(6).normal(size=(n, 5))
    assert np.abs(csrbf.global_matvec(pts, cubic, x) - a @ x).max() < 1e-10 * np.abs(a).max()
    assert np.abs(csrbf.global_matvec(pts, cubic, x[:, 0]) - a @ x[:, 0]).max() < 1e-10 * np.abs(a).max()
    m = np.zeros((n + 4, n + 4), order="F")
    csrbf.global_matrix(pts, cubic, m)
    assert np.abs(m[:n, :n] - a).max() < 1e-12 * np.abs(a).max()
    shift, scale = rbf._global_scaling(pts)
    p = np.column_stack([np.ones(n), (pts - shift) / scale])
    v, t, rr = rbf._householder(p)
    q = np.eye(n) - v @ t @ v.T
    assert np.abs(q.T @ q - np.eye(n)).max() < 1e-12
    assert np.abs((q.T @ p)[4:]).max() < 1e-12 and np.abs((q.T @ p)[:4] - rr).max() < 1e-12
    av = a @ v
    y = av @ t - 0.5 * v @ (t.T @ (v.T @ av) @ t)
    for dtype, tol in ((np.float64, 1e-12), (np.float32, 1e-6)):
        b = np.full((n - 4, n - 4), np.nan, dtype=dtype, order="F")
        csrbf.global_projected(pts, cubic, v, y, b)
        ref = (q.T @ a @ q)[4:, 4:]
        low = np.tril(np.ones_like(ref, dtype=bool))
        assert np.abs(b[low] - ref[low]).max() < tol * np.abs(ref).max()
        assert np.isnan(b[~low]).all()                                   # only the lower triangle
    w = np.random.default_rng(7).normal(size=n)
    poly = np.array([0.3, -0.2, 0.5, 0.1])
    g = np.random.default_rng(8).uniform(-1.5, 1.5, (700, 3))
    rg = np.linalg.norm(g[:, None] - pts[None], axis=2)
    ref = (rg ** 3 if cubic else -rg) @ w + poly[0] + ((g - shift) / scale) @ poly[1:]
    assert np.abs(csrbf.global_sum(g, pts, w, cubic, shift, scale, poly) - ref).max() < 1e-10 * np.abs(ref).max()


def test_global_field_intervals_contain_values():
    p = _capped_sphere(n=800)
    g = rbf.fit(p, normals=p, method="global")
    assert g.report["solver"].startswith("projected cholesky")
    rng = np.random.default_rng(9)
    lo = rng.uniform(-1.3, 1.1, (200, 3))
    lo[:40] = g.centers[:40] - rng.uniform(0.0, 0.1, (40, 3))             # boxes holding centres,
    lo[40:50] = g.centers[40:50] - 0.05                                   # centred on them,
    hi = lo + rng.uniform(0.0, 0.4, (200, 3))
    hi[40:50] = g.centers[40:50] + 0.05
    hi[50:60] = lo[50:60]                                                 # and points
    flo, fhi = g.interval(lo, hi)
    # the curvature bound alone (not met with the Lipschitz bound), on the spline itself
    slo, shi = csrbf.global_interval(lo, hi, g.centers, g.weights, g.shift, g.scale, g.poly)
    for i in range(200):
        q = np.vstack([rng.uniform(lo[i], hi[i], (200, 3)), box_corners(lo[i:i + 1], hi[i:i + 1])[0]])
        v = g(q)
        assert flo[i] <= v.min() and v.max() <= fhi[i]
        s = csrbf.global_sum(q, g.centers, g.weights, False, g.shift, g.scale, g.poly)
        assert slo[i] <= s.min() and s.max() <= shi[i]
    # never wider than the Lipschitz bound f(c) -+ L r, and far narrower on small boxes
    llo, lhi = volcsg.Shape._interval(g, lo, hi)
    assert np.all(flo >= llo - 1e-9) and np.all(fhi <= lhi + 1e-9)
    assert np.median((fhi - flo)[60:] / (lhi - llo)[60:]) < 0.2
    # the far centres to second order: never wider than the curvature bound tau alone
    # (numpy, every centre), and narrower on small boxes away from the centres
    c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    rho = np.linalg.norm(h, axis=1)[:, None]
    d = c[:, None, :] - g.centers[None]
    r = np.linalg.norm(d, axis=2)
    tau = np.minimum(2 * rho, rho ** 2 / (2 * np.maximum(r - rho, 1e-300)))
    v = csrbf.global_sum(c, g.centers, g.weights, False, g.shift, g.scale, g.poly)
    grad = -np.einsum("bjk,j->bk", d / np.maximum(r, 1e-300)[..., None], g.weights) + g.poly[1:] / g.scale
    lin = np.abs(grad) * h
    tlo = v - lin.sum(axis=1) - (np.maximum(g.weights, 0) * tau).sum(axis=1)
    thi = v + lin.sum(axis=1) + (np.maximum(-g.weights, 0) * tau).sum(axis=1)
    assert np.all(slo >= tlo - 1e-8) and np.all(shi <= thi + 1e-8)
    small = (rho[:, 0] > 0) & (rho[:, 0] < 0.15) & (r.min(axis=1) > 3 * rho[:, 0])
    assert small.sum() >= 10 and np.median((shi - slo)[small] / (thi - tlo)[small]) < 0.9
    assert g.lipschitz >= np.abs(g.weights).sum()                        # the proof's constant
    g([(0.0, 0.0, 0.0)])
    again = pickle.loads(pickle.dumps(g))
    assert "_columns" not in again.__dict__ and np.array_equal(again(p[:50]), g(p[:50]))


@pytest.mark.parametrize("points, normals, match", [
    (np.zeros((5, 3)), None, "at least 10 points"),
    (np.column_stack([np.linspace(0, 1, 50)] * 3), None, "collinear"),
    (np.vstack([np.random.default_rng(0).normal(size=(50, 3)), [[np.nan, 0, 0]]]), None, "NaN"),
    (np.random.default_rng(0).normal(size=(50, 3)), np.ones((49, 3)), r"normals must match points: got \(49, 3\)"),
    (np.random.default_rng(0).normal(size=(50, 2)), None, r"shape \(N, 3\)"),
])
def test_fit_input_errors(points, normals, match):
    with pytest.raises(rbf.FitError, match=match):
        rbf.fit(points, normals=normals)


def test_fit_parameter_errors():
    p = _capped_sphere(n=500)
    with pytest.raises(volcsg.ParameterError, match="kernel must be one of"):
        rbf.fit(p, normals=p, kernel="gauss")
    with pytest.raises(volcsg.ParameterError, match="support must be a positive number"):
        rbf.fit(p, normals=p, support=-1)
    with pytest.raises(volcsg.ParameterError, match="method must be"):
        rbf.fit(p, normals=p, method="fast")
    with pytest.raises(volcsg.ParameterError, match="separation must be a positive number, got 0"):
        rbf.fit(p, normals=p, separation=0)


def test_ellipsoid_with_a_cap_cut_away():
    radii = np.array([1.0, 0.7, 0.5])
    m = volcsg.mesh(volcsg.sample(volcsg.ellipsoid(radii), 0.03))
    p, n = surface_samples(m, 8000, seed=2)
    keep = p[:, 2] < 0.3                      # the top cusp (z > 0.3 of 0.5) is missing
    f = rbf.fit(p[keep], normals=n[keep])
    out = volcsg.mesh(volcsg.sample(f, 0.03))
    rep = volcsg.validate(out)
    assert rep.ok and rep.genus == 0
    # first-order distance to the ellipsoid: | |v / r| - 1 | * min(r) <= true distance <= ...
    g = np.linalg.norm(out.vertices / radii, axis=1)
    err = np.abs(g - 1) * radii.min()
    cusp = out.vertices[:, 2] > 0.32
    assert err[~cusp].max() < 0.02 and err[cusp].max() < 0.06


def test_guides_reach_only_the_coarse_levels():
    rng = np.random.default_rng(5)
    p = rng.normal(size=(3000, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    cap = p[:, 2] > 0.7
    data, guides = p[~cap], p[cap][::4] * 1.05          # guides: a cap a little outside
    plain = rbf.fit(data, normals=data)
    unused = rbf.fit(data, normals=data, guides=(guides, guides), guide_support=1e9)
    used = rbf.fit(data, normals=data, guides=(guides, guides), guide_support=0.2)
    x = rng.uniform(-1.2, 1.2, (2000, 3))
    assert np.array_equal(plain(x), unused(x))         # no level wide enough: no effect
    top = np.array([[0.0, 0.0, 1.02]])
    assert used(top)[0] > plain(top)[0]                 # the guides lift the cap
    with pytest.raises(rbf.FitError, match="guide_support"):
        rbf.fit(data, normals=data, guides=(guides, guides))
    # sparser guides on the same levels: fewer constraints, still lifting the cap
    sparse = rbf.fit(data, normals=data, guides=(guides, guides), guide_support=0.2, guide_separation=0.4)
    assert sparse.report["constraints"] < used.report["constraints"] and sparse(top)[0] > plain(top)[0]
    for bad in (0.0, -1.0, float("nan"), True):
        with pytest.raises(volcsg.ParameterError, match="guide_separation"):
            rbf.fit(data, normals=data, guides=(guides, guides), guide_support=0.2, guide_separation=bad)


def _pole(f):
    """Where the field's zero surface crosses the +z axis between 0.7 and 1.3."""
    t = np.linspace(0.7, 1.3, 6001)
    return t[np.argmin(np.abs(f(np.column_stack([0 * t, 0 * t, t]))))]


def test_global_base_fills_the_cap_and_barely_moves_with_the_points_order():
    p = _capped_sphere()
    poles = {}
    for base in (None, 400):
        poles[base] = []
        for s in range(3):
            q = p if s == 0 else p[np.random.default_rng(s).permutation(len(p))]
            f = rbf.fit(q, normals=q, base=base, base_support=0.3 if base else None)
            poles[base].append(_pole(f))
    assert all(lv["support"] <= 0.3 for lv in f.report["levels"]) and f.report["base"]["constraints"] > 400
    assert np.abs(np.array(poles[400]) - 1).max() < 0.05          # the cap's top, 1.6 wide a hole
    # the points' order picks the Poisson-disk subsets: the coarse levels swing, the base not
    assert np.ptp(poles[400]) < 0.5 * np.ptp(poles[None])
    lo = np.array([[-0.3, -0.3, 0.7], [0.5, 0.5, -0.2]])
    flo, fhi = f.interval(lo, lo + 0.2)
    x = np.random.default_rng(1).uniform(lo[:, None], lo[:, None] + 0.2, (2, 500, 3))
    for k in range(2):
        v = f(x[k])
        assert flo[k] <= v.min() and v.max() <= fhi[k]
    m = volcsg.mesh(volcsg.sample(f, 0.05))
    assert volcsg.validate(m).ok
    assert np.array_equal(pickle.loads(pickle.dumps(f))(x[0]), f(x[0]))
    for bad in (5, 2.5, True):
        with pytest.raises(volcsg.ParameterError, match="base must be a whole number"):
            rbf.fit(p, normals=p, base=bad)
    with pytest.raises(volcsg.ParameterError, match="base_support must be a positive number"):
        rbf.fit(p, normals=p, base=400, base_support=0)
    with pytest.raises(rbf.FitError, match="global base"):
        rbf.fit(p, values=p[:, 2], base=400)


@pytest.mark.parametrize("kernel", sorted(KERNELS))
def test_taylor_hessian_matches_finite_differences_and_bounds_hold(cloud, kernel):
    c, w = cloud
    rho = 0.5
    t = CellTable(c, w, rho)
    k = KERNELS[kernel]
    x = np.random.default_rng(4).uniform(-0.8, 0.8, (50, 3))
    x[:3] = c[:3]                                        # at a centre: distance 0
    val, grad, hess = np.zeros(50), np.zeros((50, 3)), np.zeros((50, 6))
    h2, h3 = csrbf.add_taylor(t, k, x, np.full(50, 0.05), val, grad, hess)

    def f(p):
        return csrbf.sum_reference(p, c, w, rho, kernel)
    eps = 1e-4
    e = np.eye(3) * eps
    assert np.allclose(val, f(x), rtol=1e-12, atol=1e-12)
    fd = np.stack([(f(x + e[i]) - f(x - e[i])) / (2 * eps) for i in range(3)], axis=1)
    assert np.allclose(grad, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())
    num = np.empty((50, 3, 3))
    for i in range(3):
        for j in range(3):
            num[:, i, j] = (f(x + e[i] + e[j]) - f(x + e[i] - e[j]) - f(x - e[i] + e[j]) + f(x - e[i] - e[j])) / (4 * eps ** 2)
    got = hess[:, [0, 3, 4, 3, 1, 5, 4, 5, 2]].reshape(50, 3, 3)
    assert np.allclose(got, num, rtol=1e-4, atol=1e-3 * np.abs(num).max())
    # the third-order remainder holds at random points within the radius
    for _ in range(5):
        d = np.random.default_rng(_).normal(size=(50, 3))
        d *= (0.05 * np.random.default_rng(_ + 9).uniform(0, 1, (50, 1))) / np.linalg.norm(d, axis=1, keepdims=True)
        quad = 0.5 * np.einsum("ni,nij,nj->n", d, got, d)
        rest = f(x + d) - (val + np.einsum("ni,ni->n", grad, d) + quad)
        assert np.all(np.abs(rest) <= h3 * np.linalg.norm(d, axis=1) ** 3 / 6 + 1e-12)
        assert np.all(np.abs(rest + quad) <= 0.5 * h2 * np.linalg.norm(d, axis=1) ** 2 + 1e-12)


def test_global_interval_covers_tiny_boxes_far_from_the_origin():
    """The global spline's kernel takes a box's half extents from its rounded centre and
    budgets the rounding of x - c_j at the coordinates' scale (a hostile review found
    boxes of 1e-6 radius at 1e6 from the origin losing their corners: 135 of 200)."""
    p = _capped_sphere(n=400) + 1e6
    g = rbf.fit(p, normals=p - 1e6, method="global")
    rng = np.random.default_rng(2)
    c = p[rng.integers(0, len(p), 300)] + rng.normal(0, 0.05, (300, 3))
    w = rng.uniform(1, 40, (300, 1)) * np.spacing(1e6)
    lo, hi = c - w * rng.uniform(0.1, 1, (300, 3)), c + w * rng.uniform(0.1, 1, (300, 3))
    flo, fhi = csrbf.global_interval(lo, hi, g.centers, g.weights, g.shift, g.scale, g.poly)
    corners = np.stack([np.where(np.array(b, bool), hi, lo) for b in np.ndindex(2, 2, 2)], axis=1)
    v = csrbf.global_sum(corners.reshape(-1, 3), g.centers, g.weights, False, g.shift, g.scale, g.poly)
    v = v.reshape(300, 8)
    assert np.all(flo[:, None] <= v) and np.all(v <= fhi[:, None])
    assert np.median(fhi - flo) < 1e-3 * np.ptp(v.ravel()) + 1e-6      # and still a useful bound
