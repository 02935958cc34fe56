"""The excitation protocol (`gearjax.mesh.excitation_base`): every excitation type is a final
`AbstractExcitation`; its table over the hunting period is its force; `combine` sums;
nothing in gearjax tells excitations apart by duck typing."""
import ast
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gearjax  # noqa: F401  (float64)
from gearjax.dynamics.ode import PeriodicForce as OdePeriodicForce
from gearjax.mesh.excitation import MeshExcitation
from gearjax.mesh.excitation_base import (AbstractExcitation, PeriodicForce, SumExcitation, combine, period_grid,
                                          periodic_lookup)
from gearjax.mesh.faults import FaultForce
from gearjax.mesh.modulation import EccentricityForce, combine_excitations

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "gearjax"
Z_P, Z_G = 5, 7


def _mesh(lookup="mesh"):
    rng = np.random.default_rng(0)
    n = 33
    lam = np.linspace(0.0, 1.0, n)
    shape = np.sin(np.pi * lam) ** 2
    P = jnp.asarray(rng.normal(size=(Z_P, 1)) * shape + 0.1 * rng.normal(size=(Z_P, n)))
    G = jnp.asarray(rng.normal(size=(Z_G, 1)) * shape + 0.1 * rng.normal(size=(Z_G, n)))
    return MeshExcitation(P=P, G=G, lam_max=jnp.asarray(1.3), eps_alpha=jnp.asarray(1.6), n_pairs=3, lookup=lookup)


def _ecc(lookup="mesh"):
    ph = np.linspace(0.0, 1.0, 64, endpoint=False)
    gms = jnp.asarray(3e8 + 4e7 * np.cos(2 * np.pi * ph) + 1e7 * np.sin(6 * np.pi * ph))
    return EccentricityForce(gms=gms, e_m=jnp.asarray([5e-6, 8e-6]), phase=jnp.asarray([0.3, -1.1]),
                             hx=jnp.asarray([0.2, -0.2]), hy=jnp.asarray([0.9, -0.9]), teeth=(Z_P, Z_G), lookup=lookup)


def _fault(lookup="mesh"):
    tau = period_grid(Z_P, 16)
    return FaultForce(values=jnp.exp(-((tau - 2.0) / 0.4) ** 2) * 50.0, n_per_mesh=16, lookup=lookup)


def _periodic(lookup="mesh"):
    tau = period_grid(3, 8)
    return PeriodicForce(values=jnp.cos(2 * jnp.pi * tau / 3) + 0.5 * jnp.sin(4 * jnp.pi * tau), n_per_mesh=8,
                         lookup=lookup)


def _sum(lookup="mesh"):
    return combine([_mesh(lookup), _ecc(lookup)])


MAKERS = {"MeshExcitation": _mesh, "EccentricityForce": _ecc, "FaultForce": _fault, "PeriodicForce": _periodic,
          "SumExcitation": _sum}


def test_every_type_is_a_final_abstract_excitation():
    for name, make in MAKERS.items():
        e = make()
        assert type(e).__name__ == name
        assert isinstance(e, AbstractExcitation), name
        assert e.lookup == "mesh" and make("nominal").lookup == "nominal"
        assert isinstance(e.hunting_period, int) and isinstance(e.pair_curves, bool)
    assert _mesh().pair_curves and not any(MAKERS[n]().pair_curves for n in MAKERS if n != "MeshExcitation")
    subs = AbstractExcitation.__subclasses__()
    assert {c.__name__ for c in subs} == set(MAKERS)
    for c in subs:
        assert getattr(c, "__final__", False), c.__name__     # typing.final: not subclassed further
        assert not c.__subclasses__(), c.__name__
    assert OdePeriodicForce is PeriodicForce                   # the dynamics name still resolves
    with pytest.raises(TypeError):
        AbstractExcitation()


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_table_over_the_hunting_period_is_the_force(name):
    e = MAKERS[name]()
    n = 16
    H = e.hunting_period
    tab = e.tabulate(n)
    assert isinstance(tab, PeriodicForce) and tab.lookup == e.lookup and tab.hunting_period == H
    tau = period_grid(H, n)
    f = np.asarray(e.force(tau))
    scale = np.max(np.abs(f))
    np.testing.assert_allclose(np.asarray(tab.values), f, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(np.asarray(tab.force(tau)), f, rtol=0, atol=1e-12 * scale)
    # the hunting period is a period
    np.testing.assert_allclose(np.asarray(e.force(tau + H)), f, rtol=0, atol=1e-9 * scale)
    # under vmap (a batch of two), as the solvers tabulate
    batch = jax.tree_util.tree_map(lambda v: jnp.stack([v, v]), e)
    vals = jax.vmap(lambda b: b.tabulate(n).values)(batch)
    np.testing.assert_allclose(np.asarray(vals), np.stack([f, f]), rtol=0, atol=1e-12 * scale)


def test_combine_sums_forces():
    a, b = _mesh(), _ecc()
    s = combine([a, None, b])
    assert isinstance(s, SumExcitation) and s.parts == (a, b) and s.lookup == "mesh"
    assert s.hunting_period == a.hunting_period
    tau = jnp.linspace(-3.0, 80.0, 1001)
    np.testing.assert_array_equal(np.asarray(s.force(tau)), np.asarray(a.force(tau) + b.force(tau)))
    f = _fault()
    s3 = combine([s, f])                                       # flattened, order kept
    assert s3.parts == (a, b, f)
    np.testing.assert_allclose(np.asarray(s3.force(tau)), np.asarray(a.force(tau) + b.force(tau) + f.force(tau)),
                               rtol=0, atol=1e-12 * float(jnp.max(jnp.abs(s3.force(tau)))))
    assert combine([None, a]) is a and combine([]) is None and combine_excitations(a, None, b).parts == (a, b)
    with pytest.raises(ValueError, match="different phases"):
        combine([a, _ecc("nominal")])
    with pytest.raises(ValueError, match="AbstractExcitation"):
        combine([a, object()])
    # a fault's force with another excitation: their sum, looked up by the other's phase
    w = f.with_other(_mesh("nominal"))
    assert isinstance(w, SumExcitation) and w.lookup == "nominal"
    np.testing.assert_array_equal(np.asarray(w.force(tau)), np.asarray(f.force(tau) + _mesh().force(tau)))
    np.testing.assert_array_equal(np.asarray(periodic_lookup(f.values, tau, 16)), np.asarray(f.force(tau)))


def _calls(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            yield node


# hasattr on things that are not excitations: `_checks` on numbers (0-d arrays), `_diffrax`
# on diffrax's term wrappers
HASATTR_ALLOWED = {"_checks.py", "dynamics/modal/_diffrax.py"}


def test_no_duck_typing_on_excitations():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for call in _calls(tree):
            strings = {a.value for a in call.args if isinstance(a, ast.Constant) and isinstance(a.value, str)}
            if call.func.id == "hasattr" and rel not in HASATTR_ALLOWED:
                found.append(f"{rel}:{call.lineno}: hasattr")
            if call.func.id in ("getattr", "hasattr") and strings & {"lookup", "P", "G", "values", "hunting_period"}:
                found.append(f"{rel}:{call.lineno}: {call.func.id}({', '.join(sorted(strings))})")
    assert not found, "duck typing on excitations (use AbstractExcitation's interface):\n" + "\n".join(found)
