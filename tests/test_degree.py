"""``mesh.degree: 2``: P2/Q2 displacement and temperature.

* the coupled manufactured solution converges at the orders of the degree (3 in L2,
  2 in H1, for u and ϑ);
* steady 1D Pennes through the four layers: the nodal error falls at order 4 (the
  closed form is smooth within each layer and the layers are meshed exactly), and the
  degree-2 error on the config's mesh is below the degree-1 error on a mesh 4 times finer;
* config rules: quadrature degree 4 unless given, refusals name the key and the value;
* the XDMF carries the nodal values of the P2/Q2 fields (ParaView reads P1/Q1 fields).
"""

import re

import numpy as np
import pytest
import yaml
from mpi4py import MPI

from skin_fenicsx.evidence import verification as VER
from skin_fenicsx.evidence.analytic import check_pennes
from skin_fenicsx.config import ConfigError, config_from_dict
from skin_fenicsx.app.scene import run_scene

from conftest import CONFIGS
from test_stability import small_scene

COMM = MPI.COMM_WORLD


@pytest.mark.slow
@pytest.mark.parametrize("cell", ["hexahedron", "tetrahedron"])
def test_degree2_mms_rates(cell):
    """Coupled manufactured solution (ν = 0.48, one backward-Euler step from the exact
    previous state), n = 2, 4, 8: orders 3 (L2) and 2 (H1) for u and ϑ."""
    rows = [VER.spatial_level(n, cell, quadrature_degree=4, degree=2, comm=COMM)
            for n in (2, 4, 8)]
    h = [r["h"] for r in rows]
    rate = {k: VER.observed_rates(h, [r[k] for r in rows])[-1]
            for k in ("u_L2", "u_H1", "T_L2", "T_H1")}
    assert rate["u_L2"] > 2.8 and rate["T_L2"] > 2.8, rate
    assert rate["u_H1"] > 1.9 and rate["T_H1"] > 1.9, rate


def _pennes(degree: int) -> dict:
    data = yaml.safe_load((CONFIGS / "verification" / "pennes_steady.yaml").read_text())
    data["mesh"]["degree"] = degree
    return config_from_dict(data)


def test_degree2_pennes_steady(shared_tmp):
    """The four-layer steady Pennes profile at the probes (mesh nodes): Q2 converges at
    order 4 or more there, and on the config's mesh it is closer than Q1 at 4x the cells."""
    q1 = check_pennes(_pennes(1), shared_tmp / "q1", factors=(1, 4), comm=COMM)
    q2 = check_pennes(_pennes(2), shared_tmp / "q2", factors=(1, 2), comm=COMM)
    e1 = [lv["max_error"] for lv in q1["levels"]]
    e2 = [lv["max_error"] for lv in q2["levels"]]
    assert all(lv["status"] == "completed" for lv in q1["levels"] + q2["levels"])
    assert np.log2(e2[0] / e2[1]) >= 3.5, e2
    assert e2[0] < e1[1], (e1, e2)


def test_degree2_config_rules():
    cfg = config_from_dict(small_scene(mesh={"degree": 2}))
    assert cfg.solver.quadrature_degree == 4 and cfg.solver.blocks == "direct"
    assert config_from_dict(small_scene(mesh={"degree": 2}, solver={"quadrature_degree": 5})) \
        .solver.quadrature_degree == 5
    for sections, key, value in (
            (dict(solver={"quadrature_degree": 2}), "solver.quadrature_degree", "2"),
            (dict(physics={"volumetric": "fbar"}), "physics.volumetric", "fbar"),
            (dict(physics={"volumetric": "mixed"}), "physics.volumetric", "mixed"),
            (dict(physics={"heat_quadrature": "vertex"}), "physics.heat_quadrature", "vertex"),
            (dict(physics={"lumped_capacity": True}), "physics.lumped_capacity", "True"),
            (dict(physics={"vertex_layers": ["dermis"]}), "physics.vertex_layers", "dermis"),
            (dict(solver={"linear": "fieldsplit", "blocks": "mg"}), "solver.blocks", "mg")):
        data = small_scene(mesh={"degree": 2}, **sections)
        with pytest.raises(ConfigError, match=re.escape(key)) as err:
            config_from_dict(data)
        assert value in str(err.value)
    with pytest.raises(ConfigError, match="mesh.degree"):
        config_from_dict(small_scene(mesh={"degree": 3}))


def test_degree2_fields_are_written_at_the_nodes(shared_tmp):
    """A short coupled run with damage: u, ϑ and log10 Ω go to the XDMF as nodal P1/Q1
    fields (one value per mesh node), and the probes at the nodes equal the solution."""
    data = small_scene(mesh={"degree": 2}, time={"t_end": 1.0, "dt_max": 0.5},
                       damage={"model": "henriques"})
    out = shared_tmp / "run"
    summary = run_scene(config_from_dict(data), out, comm=COMM, quiet=True)
    assert summary["status"] == "completed"
    if COMM.rank != 0:
        return
    text = (out / "fields.xdmf").read_text()
    n_nodes = int(re.search(r'<Geometry[^>]*>\s*<DataItem Dimensions="(\d+) 3"', text).group(1))
    for name, width in (("displacement", 3), ("temperature_C", 1), ("log10_omega", 1)):
        dims = re.findall(rf'<Attribute Name="{name}"[^>]*Center="Node">\s*'
                          rf'<DataItem Dimensions="(\d+) (\d+)"', text)
        assert dims and all(int(n) == n_nodes and int(w) == width for n, w in dims), \
            (name, dims, n_nodes)
    # the patch is at 90 °C: a node of it reads 90 °C
    assert summary["snapshots"]["1"]["max_temperature_C"] == pytest.approx(90.0, abs=1e-9)
