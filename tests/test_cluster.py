"""Tiles on a real Dask LocalCluster of two worker processes: the serial meshes, a
worker killed mid-run, failures named by tile, the CLI's --workers / --scheduler."""
import json
import os
import signal
import subprocess
import sys

import cloudpickle
import numpy as np
import pytest

import volcsg
from volcsg.fields import rbf
from volcsg.cli import main
from volcsg.parallel.cluster import Cluster
from volcsg.scene import load_scene
from volcsg.parallel.tiles import TileError, extract

from test_tiles import SCENES, Broken, same_mesh

cloudpickle.register_pickle_by_value(sys.modules["test_tiles"])   # workers cannot import tests/
THREAD_SETTINGS = {k: os.environ.get(k) for k in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}


@pytest.fixture(scope="module")
def cluster():
    with Cluster(workers=2) as c:
        yield c


def test_the_cluster_leaves_this_process_thread_settings_alone(cluster):
    # Dask's nanny writes pre-spawn-environ into this process's environment; a changed
    # NUMBA_NUM_THREADS here made numba refuse every later compilation (a fresh clone's
    # cold kernel cache compiles after the cluster tests)
    assert {k: os.environ.get(k) for k in THREAD_SETTINGS} == THREAD_SETTINGS
    threads = cluster.client.run(lambda: os.environ.get("NUMBA_NUM_THREADS"))
    assert set(threads.values()) == {str(max(1, (os.cpu_count() or 1) // 2))}


def serial(shape, h):
    g = volcsg.sample(shape, h)
    return g, volcsg.mesh(g)


def check(shape, h, cluster):
    g, m = serial(shape, h)
    g2, m2, st = extract(shape, h, cluster=cluster)
    same_mesh(m, m2)
    assert np.array_equal(m.vertices, m2.vertices) and np.array_equal(m.faces, m2.faces)   # same order too
    assert g2.active_voxels == g.active_voxels
    return st


def test_two_workers_give_the_serial_csg_classic(cluster):
    assert cluster.workers == 2
    st = check(load_scene(SCENES / "csg_classic.toml").objects["part"], 2.7 / 160, cluster)
    assert st["tiles"] == 8 and st["processes"] == 2
    assert st["cluster"]["workers"] == 2 and st["cluster"]["kind"] == "local"


def test_two_workers_give_the_serial_drilled_molar(cluster):
    dm = load_scene(SCENES / "drilled_molar.toml").objects["damaged"]
    lo, hi = dm.bounds
    check(dm, float((hi - lo).max()) / 128, cluster)


def test_two_workers_give_the_serial_rbf_filled_shape(cluster):
    rng = np.random.default_rng(0)
    v = rng.normal(size=(3000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v = v[v[:, 2] < 0.6]                                  # a capped sphere: the fit closes the cap
    f = rbf.fit(v, normals=v)
    check(f, 0.03, cluster)


class KillOne(Cluster):
    """The test's cluster: after the first tile arrives, SIGKILL one worker process."""

    def __init__(self, inner):
        self.__dict__.update(inner.__dict__)
        self.killed = None

    def map_tiles(self, shape, plan, tiles):
        it = super().map_tiles(shape, plan, tiles)
        yield next(it)
        pids = sorted(self.worker_pids().values())
        self.killed = pids[-1]
        os.kill(self.killed, signal.SIGKILL)
        yield from it


def test_a_worker_killed_mid_run_gives_the_same_result(cluster):
    part = load_scene(SCENES / "csg_classic.toml").objects["part"]
    h = 2.7 / 300
    _, m = serial(part, h)
    k = KillOne(cluster)
    _, m2, st = extract(part, h, cluster=k)
    assert st["tiles"] == 8
    assert k.killed is not None and k.killed not in cluster.worker_pids().values()
    same_mesh(m, m2)


def test_a_failing_task_names_its_tile(cluster):
    with pytest.raises(TileError, match=r"tile at voxel \[.*\] \(world box .*FloatingPointError"):
        extract(Broken(), 1 / 80, cluster=cluster)


def test_cluster_arguments():
    with pytest.raises(volcsg.ParameterError, match="not neither"):
        Cluster()
    with pytest.raises(volcsg.ParameterError, match="not both"):
        Cluster(workers=2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(volcsg.ParameterError, match="workers must be"):
        Cluster(workers=0)


def test_cli_workers_gives_the_serial_files_and_bad_flags_exit_2(tmp_path, capsys, cluster):
    scene = str(SCENES / "csg_classic.toml")
    assert main(["run", scene, "-o", str(tmp_path / "a"), "--voxel-size", "0.04", "-q"]) == 0
    addr = cluster.client.scheduler.address
    assert main(["run", scene, "-o", str(tmp_path / "b"), "--voxel-size", "0.04", "-q",
                 "--scheduler", addr]) == 0
    a = volcsg.load_mesh(tmp_path / "a" / "part.ply")
    b = volcsg.load_mesh(tmp_path / "b" / "part.ply")
    same_mesh(a, b, tol=1e-6)
    rep = json.loads((tmp_path / "b" / "report.json").read_text())
    assert rep["objects"]["part"]["sampling"]["cluster"]["scheduler"] == addr
    capsys.readouterr()
    for argv, msg in ((["--workers", "0"], "argument --workers: must be a whole number >= 1, got '0'"),
                      (["--workers", "2", "--scheduler", addr], "not allowed with argument")):
        with pytest.raises(SystemExit) as e:
            main(["run", scene, "-o", str(tmp_path / "c")] + argv)
        assert e.value.code == 2 and msg in capsys.readouterr().err
    assert main(["run", scene, "-o", str(tmp_path / "c"), "-q", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "scheduler 'tcp://127.0.0.1:1': cannot connect" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_serial_runs_do_not_import_dask(tmp_path):
    code = ("import sys, volcsg, volcsg.cli, volcsg.parallel.tiles\n"
            f"volcsg.cli.main(['run', {str(SCENES / 'csg_classic.toml')!r}, '-o', {str(tmp_path)!r}, "
            "'--voxel-size', '0.1', '-q'])\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize("method", ["csrbf", "blend"])
def test_restore_on_the_cluster_gives_the_serial_restoration(cluster, method):
    ball = volcsg.sphere(1.0)
    drill = volcsg.drill((0.3, 0.2, 2.0), (0, 0, -1), 0.8, 1.5)
    kw = dict(method=method, voxel_size=0.05, reference=ball, seed=3)
    a = volcsg.restore(ball - drill, drill, **kw)
    b = volcsg.restore(ball - drill, drill, cluster=cluster, **kw)
    same_mesh(a.mesh, b.mesh)
    assert b.report.hole_max == pytest.approx(a.report.hole_max, rel=1e-9)
    assert b.grid.stats["cluster"]["workers"] == 2


class Unpicklable(volcsg.Shape):
    """A shape holding something that cannot travel (an open file)."""

    def __init__(self, path):
        super().__init__(((-1, -1, -1), (1, 1, 1)))
        self.handle = open(path, "w")

    def _eval(self, p):
        return 1.0 - np.linalg.norm(p, axis=1)


def test_a_shape_that_cannot_travel_is_a_clear_error(cluster, tmp_path):
    s = Unpicklable(tmp_path / "f")
    with pytest.raises(volcsg.VolcsgError, match=r"the shape \(Unpicklable\) cannot be sent to the workers"):
        extract(s, 0.1, cluster=cluster)
    s.handle.close()


def test_cli_extract_streams_the_run_mesh(tmp_path, capsys, cluster):
    scene = str(SCENES / "csg_classic.toml")
    assert main(["run", scene, "-o", str(tmp_path / "run"), "--voxel-size", "0.04", "-q"]) == 0
    out = tmp_path / "big" / "part.ply"
    assert main(["extract", scene, "-o", str(out), "--vdb", str(tmp_path / "big" / "part.vdb"),
                 "--voxel-size", "0.04", "-q", "--scheduler", cluster.client.scheduler.address]) == 0
    assert "tiles in" in capsys.readouterr().out
    same_mesh(volcsg.load_mesh(tmp_path / "run" / "part.ply"), volcsg.load_mesh(out), tol=1e-6)
    g = volcsg.load_grid(tmp_path / "big" / "part.vdb")
    assert g.active_voxels == volcsg.load_grid(tmp_path / "run" / "part.vdb").active_voxels
    assert main(["extract", scene, "-o", str(tmp_path / "x.ply"), "--object", "nope", "-q"]) == 2
    assert "--object: no object 'nope'" in capsys.readouterr().err
    assert main(["extract", scene, "-o", str(tmp_path / "x.stl"), "-q"]) == 2
    assert "written as PLY" in capsys.readouterr().err
    assert not (tmp_path / "x.ply").exists() and not (tmp_path / "x.stl").exists()


def test_a_mesh_shape_drilled_gives_the_serial_mesh_on_two_workers(cluster):
    import manifold3d as m3
    mm = (m3.Manifold.cube((2, 2, 1.2), center=True) + m3.Manifold.sphere(0.8, 64)).to_mesh()
    part = volcsg.from_mesh(volcsg.Mesh(mm.vert_properties[:, :3], mm.tri_verts), voxel_size=0.04)
    st = check(part - volcsg.cylinder(0.35, 3.0), 0.04, cluster)
    assert st["processes"] == 2
