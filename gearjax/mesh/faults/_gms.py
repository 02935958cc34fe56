"""The faulty GMS: at any mesh phases (`faulty_gms_at`: the healthy mesh stiffness plus each
faulted pair's change over its strips, the displacement force, the axial load moments)
and over the fault's period on the simulator's grid (`faulty_gms`, `FaultyGMS`; cell
means through `healthy_cells`), compiled once per fault set.
"""
from __future__ import annotations

from typing import Optional

import equinox as eqx
import jax
import jax.numpy as jnp

from ..geometry import GearPair, GearPairConfig
from ..gms import gms_cycle
from ..stiffness import (GMSOptions, default_n_pairs, load_moments, mesh_stiffness, n_slices_for, paper_slices,
                         single_pair_stiffness, stiffness_table)
from ._cuts import _crossings
from ._group import bgu_line_of_action, through_bgu_displacement
from ._sections import _check_sizes, _healthy_compliances, _pair_strips, _rows, fault_tables
from ._specs import FaceFault, _by_tooth, check_faults, fault_period


class FaultyGMS(eqx.Module):
    """Faulty GMS over n_periods mesh cycles: tau (N,) [mesh cycles], gms (N,) [N/m],
    healthy (N,) the same without faults, force (N,) the faults' displacement force
    sum_n k_n e_n [N] (kept-contact recesses; 0 otherwise), n_per_mesh points per mesh."""

    tau: jnp.ndarray
    gms: jnp.ndarray
    healthy: jnp.ndarray
    force: jnp.ndarray
    n_periods: int = eqx.field(static=True)
    n_per_mesh: int = eqx.field(static=True)
    m1: Optional[jnp.ndarray] = None     # (N,) load moments E_k[u], E_k[u^2] (faulty_gms(..., moments=True))
    m2: Optional[jnp.ndarray] = None
    angle: Optional[jnp.ndarray] = None  # (N,) turn of the line of action [rad] (contact="bgu"; None: none)


def faulty_gms_at(cfg: GearPairConfig, faults, tau, options: GMSOptions = GMSOptions(), n_fine: int = 2049,
                  n_strips: int = 60, pair: Optional[GearPair] = None, validate: bool = True,
                  moments: bool = False):
    """(gms, healthy, force) at mesh phases tau [mesh cycles since pair 0 engaged] (any
    array; periodic with `fault_period`). Faults are validated against cfg first.

    pair: an optional runtime pair (traced) replacing cfg.to_runtime(). validate=False
    skips `check_faults` (for faults whose sizes are tracers, `with_sizes`: validate the
    nominal faults first). moments=True: (gms, healthy, force, m1, m2), with the faulty
    mesh's axial load moments (`gearjax.mesh.stiffness.load_moments`: the healthy pairs'
    plus each faulted pair's change over its strips, u = z - W/2)."""
    faults = check_faults(cfg, faults) if validate else tuple(faults)
    options.check_against(cfg)
    _check_sizes(16, n_fine, n_strips)
    pair = cfg.to_runtime() if pair is None else pair
    P = fault_period(cfg, faults)
    tau = jnp.asarray(tau, jnp.float64)
    dg = cfg._derived_float()                      # host floats (this may run under jit)
    n_pairs = default_n_pairs(dg["eps_alpha"] + dg["eps_beta"]) + 1
    n_slices = n_slices_for(cfg, options)
    table = stiffness_table(pair, options)
    healthy = mesh_stiffness(pair, table, tau, options, n_pairs, n_slices)
    W = pair.width
    if moments:
        m1h, m2h = load_moments(pair, table, tau, options, n_pairs, n_slices)
        K1, K2 = m1h * healthy, m2h * healthy
    if not faults:
        out = (healthy, healthy, jnp.zeros_like(healthy))
        return out + (m1h, m2h) if moments else out
    lam_grid, c_h = _healthy_compliances(pair, options, n_fine)
    tabs = {k: fault_tables(pair, v, k[0], options, n_fine, n_strips) for k, v in _by_tooth(faults).items()}
    zp, zg = cfg.teeth_pinion, cfg.teeth_gear
    r = pair.eps_beta / pair.eps_alpha
    spur = dg["eps_beta"] / dg["eps_alpha"] < 1e-12
    gms = healthy
    force = jnp.zeros_like(healthy)
    bgu_window = jnp.zeros_like(healthy)       # the "bgu" through faults' -h (1 - cos) / 2, on the whole mesh
    for f in faults:
        if isinstance(f, FaceFault) and f.contact == "bgu":
            h_b, la, lb = through_bgu_displacement(pair, f, options, n_fine)
            for rho in _crossings(cfg, pair, f, tau, P, (la, lb)):
                inside = (rho > 0.0) & (rho < 1.0)
                bgu_window = bgu_window - jnp.where(inside, h_b * 0.5 * (1.0 - jnp.cos(2.0 * jnp.pi * rho)), 0.0)
    for q in range(P):
        tp = tabs.get(("pinion", q % zp))
        tg = tabs.get(("gear", q % zg))
        if tp is None and tg is None:
            continue
        lam_lead = jnp.mod(tau - q, P) / pair.eps_alpha
        strips = (tp or tg)
        if options.mode == "paper" and not spur:
            ws = options.slice_width_um * 1e-6
            lam_n, k_n = paper_slices(pair, table, lam_lead, options, n_slices)
            active = k_n > 0
            # each paper slice uses the strip containing its centre
            z_n = (jnp.arange(n_slices) + 0.5) * ws
            idx = jnp.clip(jnp.floor(z_n / W * n_strips).astype(jnp.int32), 0, n_strips - 1)
            k, ke, kh_ = _pair_strips(pair, options, lam_grid, c_h, _rows(tp, idx), _rows(tg, idx), lam_n)
            kf_sum = jnp.sum(jnp.where(active, ws * k, 0.0), -1)
            kh_sum = jnp.sum(jnp.where(active, ws * kh_, 0.0), -1)
            ke_sum = jnp.sum(jnp.where(active, ws * ke, 0.0), -1)
            u, u2 = z_n - 0.5 * W, (z_n - 0.5 * W) ** 2 + ws**2 / 12.0
            dk = jnp.where(active, ws * (k - kh_), 0.0)
        else:
            lam_s = lam_lead[..., None] - r * strips.z / W
            k, ke, kh_ = _pair_strips(pair, options, lam_grid, c_h, tp, tg, lam_s)
            if options.mode == "paper":        # spur, paper mode: the loaded width floor(W/ws) ws
                scale = options.method.spur_width(pair) / W
            else:
                scale = 1.0
            kf_sum = scale * jnp.sum(strips.dz * k, -1)
            kh_sum = scale * jnp.sum(strips.dz * kh_, -1)
            ke_sum = scale * jnp.sum(strips.dz * ke, -1)
            u, u2 = strips.z - 0.5 * W, (strips.z - 0.5 * W) ** 2 + strips.dz**2 / 12.0
            dk = scale * strips.dz * (k - kh_)
        # the pair's change, relative to its healthy strips on the fine grid, applied to its
        # value in the healthy GMS (so a lost pair cancels exactly, whatever the grids)
        k_tab = single_pair_stiffness(pair, table, lam_lead, options, n_slices)
        pos = kh_sum > 1e-9 * jnp.max(kh_sum)
        ratio = jnp.where(pos, k_tab / jnp.where(pos, kh_sum, 1.0), 1.0)
        gms = gms + jnp.where(pos, ratio * kf_sum - k_tab, kf_sum - kh_sum)
        force = force + ratio * ke_sum
        if moments:
            K1 = K1 + ratio * jnp.sum(dk * u, -1)
            K2 = K2 + ratio * jnp.sum(dk * u2, -1)
    force = force + bgu_window * gms
    if not moments:
        return gms, healthy, force
    pos = gms > 1e-9 * jnp.max(healthy)
    safe = jnp.where(pos, gms, 1.0)
    return (gms, healthy, force, jnp.where(pos, K1 / safe, 0.0), jnp.where(pos, K2 / safe, W**2 / 12.0))


def healthy_cells(cfg: GearPairConfig, options: GMSOptions, n_per_mesh: int, n_periods: int):
    """The healthy table of a faulty one as the simulator's (`gms_cycle`: cell means in
    smooth mode by default), tiled over n_periods mesh periods, or None when the options
    sample points. A faulty table on cells is this plus the faults' change of the stiffness
    at the points (faulty - healthy from `faulty_gms_at`)."""
    if options.table_sampling != "cell":
        return None
    _, cells = gms_cycle(cfg.replace(crowning_um=0.0), options, n_per_mesh)
    return jnp.tile(cells, n_periods)


def faulty_gms(cfg: GearPairConfig, faults, options: GMSOptions = GMSOptions(), n_per_mesh: int = 512,
               n_fine: int = 2049, n_strips: int = 60, moments: bool = False) -> FaultyGMS:
    """The faulty GMS over its period (`fault_period` mesh cycles: the faulted tooth meets
    every tooth of the other wheel), n_per_mesh points per mesh cycle, with the healthy
    GMS and the faults' displacement force on the same grid."""
    faults = check_faults(cfg, faults)
    options.check_against(cfg)
    _check_sizes(n_per_mesh, n_fine, n_strips)
    P = fault_period(cfg, faults)
    if P * n_per_mesh > 20_000_000:
        raise ValueError(f"n_per_mesh = {n_per_mesh} is outside its valid range [8, {20_000_000 // P}] "
                         f"for a period of {P} mesh cycles")
    tau = jnp.arange(P * n_per_mesh, dtype=jnp.float64) / n_per_mesh
    res = _faulty_jit(cfg, faults, tau, options, n_fine, n_strips, moments)
    gms, healthy = res[0], res[1]
    cells = healthy_cells(cfg, options, n_per_mesh, P)
    if cells is not None:
        gms, healthy = gms - healthy + cells, cells
    m1, m2 = (res[3], res[4]) if moments else (None, None)
    angle = bgu_line_of_action(cfg, faults, tau, options, n_fine)
    return FaultyGMS(tau=tau, gms=gms, healthy=healthy, force=res[2], n_periods=P, n_per_mesh=n_per_mesh,
                     m1=m1, m2=m2, angle=angle)


def _faulty_jit(cfg, faults, tau, options, n_fine, n_strips, moments=False):
    return _faulty_compiled(cfg, faults, options, n_fine, n_strips, moments)(tau)


_COMPILED = {}


def _faulty_compiled(cfg, faults, options, n_fine, n_strips, moments=False):
    key = (cfg, faults, options, n_fine, n_strips, moments)
    if key not in _COMPILED:
        if len(_COMPILED) > 16:
            _COMPILED.clear()
        _COMPILED[key] = jax.jit(lambda t: faulty_gms_at(cfg, faults, t, options, n_fine, n_strips, validate=False,
                                                         moments=moments))
    return _COMPILED[key]
