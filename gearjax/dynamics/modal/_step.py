"""One block of K output samples (`_macro_step`, the package doc's steps 1-3): the
state-independent force at the sub-samples and its located jumps and kinks, the first-order
hold's responses and the jump cells' sums, all vectorised over the block and the batch
ahead of the chain; then the chain of ETDRK4 steps of the rank-R coupling in the
projected space, and the block's outputs.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from ..._interp import wrap
from ..etdrk4 import _block_fn
from ._algebra import _force_col, _gamma
from ._draws import _Draws, _exc_force, _exc_jumps, _force_at
from ._events import _crossings, _gms_value, _jump_model, _place_steps, _table_lookup
from ._plan import _Plan, _Static


def _macro_step(plan: _Plan, st: _Static, dr: _Draws, t0, Y):
    """Advance the state Y (2n_a, B) over one block of K samples from t0; returns the new
    state and the block's outputs (K, n_ch, B) at t0 + k / fs (package doc)."""
    K, S, M, h = st.K, st.S, st.M, st.h
    KS = K * S
    dt = jnp.dtype(st.dtype)
    n_a = st.n_active
    n2 = 2 * n_a
    B = Y.shape[-1]
    J = st.n_mesh
    R = 2 * J
    T = KS * h
    dl = h / M
    t0 = jnp.asarray(t0, jnp.float64)
    rel = dl * jnp.arange(-1, KS * M + 1, dtype=jnp.float64)              # sub-sample times - t0
    Yf = Y.astype(jnp.float64)
    q0, p0 = Yf[:n_a], Yf[n_a:]
    wcol = plan.w[:, None, None]
    ccol = plan.c[:, None, None]
    bq = jnp.concatenate([plan.b, jnp.zeros_like(plan.b)], 1)

    def events(acc, j, A, i, sigma, valid, order, rate):
        """Corrections (KS, 2n_a + 2R, B) of [X; b^T X; b^T X(h/2)] for force events of mesh
        j's h0 row at sigma in step i: jumps of size A (order 0) or kinks of slope change A
        [1/s] (order 1), added to the first-order hold of the function continued from
        before the event (package doc); and (KS, 2n_a, B) the response to the event's time
        moving by -(sigma - h/2) / nu' per unit rate of the phase residual (an impulse A G
        for a jump, a step A Gamma_0 for a kink): the residual at the event's own instant
        rather than at the step's middle."""
        Zc, Dt = acc
        kk = jnp.clip(jnp.ceil(sigma / dl - 1e-9) - 1, 0, M - 1).astype(jnp.int32)
        b2 = jnp.concatenate([plan.b[2 * j], plan.b[2 * j]])[:, None, None]
        parts = []
        for half, end in enumerate((h, 0.5 * h)):
            ka = jnp.clip(kk, 0, (M if half == 0 else M // 2) - 1)
            gq, gp = _gamma(wcol, ccol, jnp.clip(end - sigma, 0.0, None)[None], order)   # (n_a, E, B)
            tail = jnp.take(plan.T0[j, half], ka, axis=1)
            if order == 1:
                tail = jnp.take(plan.T1[j, half], ka, axis=1) - sigma[None] * tail
            corr = -b2 * jnp.concatenate([gq, gp]) - tail                   # (2n_a, E, B)
            inside = valid & (sigma <= end * (1 + 1e-12))
            parts.append(_place_steps(i, valid, corr * (A * inside)[None], KS))
        X, Xa = parts
        out = jnp.concatenate([X, jnp.einsum("rc,kcb->krb", bq, X), jnp.einsum("rc,kcb->krb", bq, Xa)], 1)
        Zc = out if Zc is None else Zc + out
        if st.phase == "state":
            shape = (_force_col(_block_fn(wcol, ccol, (h - sigma)[None], 0)) if order == 0
                     else _gamma(wcol, ccol, (h - sigma)[None], 0))
            d = -b2 * jnp.concatenate(shape) * (A * valid * (sigma - 0.5 * h) / rate[None])[None]
            d = _place_steps(i, valid, d, KS)
            Dt = d if Dt is None else Dt + d
        return Zc, Dt

    chans = []                 # (mesh j, follows the state phase, samples (KS M + 1, B), rate, Zc)
    dk_u, dk_m, dk_c, gev, Lks, cvgs = [], [], [], [], [], []
    for j, md in enumerate(dr.meshes):
        r0 = 2 * j
        cj = plan.cph[j]
        if st.phase == "state":                  # the phase and its rate from the block's start state
            ug = plan.g[j] @ q0
            vg = plan.g_slow[j] @ p0
            tau0 = md.nu * t0 + cj * (ug + md.u_s0)
            rate = md.nu + cj * vg
            tmid = (jnp.arange(KS, dtype=jnp.float64) + 0.5) * h
            Lks.append(cj * (ug[None] + vg[None] * tmid[:, None]))          # (KS, B) at the steps' middles
            cvgs.append(cj * vg)
        else:
            tau0, rate = md.nu * t0, md.nu
        tau = tau0[None] + rate[None] * rel[:, None]                          # (KS M + 2, B)
        tau_e0, rate_e = (md.nu * t0, md.nu) if md.exc_nominal else (tau0, rate)
        if md.combined:                          # f is all in the excitation's table
            st_tau = tau[1::M // 2]
            k, jumps = _gms_value(md.gms, st.gms_cells[j], st_tau, md.periods)
            fk = jnp.zeros_like(tau)
            st_dk = k - md.k_mean
        else:
            k, jumps = _gms_value(md.gms, st.gms_cells[j], tau, md.periods)
            fk = (k - md.k_mean) * dr.d_ref[r0][None]                        # the table exactly: f
            if md.offset is not None:
                fk = fk + _table_lookup(md.offset, tau)
            k, st_tau = k[1:], tau[1:]
            st_dk = _jump_model(k[::M // 2], st_tau[::M // 2], jumps) - md.k_mean   # chain: ramps as jumps
        du, dm, dc = st_dk[0:-1:2], st_dk[1::2], st_dk[2::2]
        Zk = (None, None)
        cl, n_ph = jumps.cl, jumps.n1
        gsum = [0.0] * (5 if st.phase == "state" else 2)      # the cells' jump responses, summed (below)
        for ci in range(jumps.n_c):
            # f: the table's ramp exactly, two kinks of slope +-J n nu' at the cell's ends
            for pos, sign in ((cl[ci] / n_ph, 1.0), ((cl[ci] + 1.0) / n_ph, -1.0)):
                _, valid, i, sigma, cnt = _crossings(tau0, rate, pos, T, h, st.n_events[j])
                A = sign * jumps.at(ci, cnt) * n_ph * rate[None] * valid          # slope change [1/s]
                Zk = events(Zk, j, A * dr.d_ref[r0][None], i, sigma, valid, 1, rate)
            # the chain's dk: a jump J at the cell's centre
            _, valid, i, sigma, cnt = _crossings(tau0, rate, (cl[ci] + 0.5) / n_ph, T, h, st.n_events[j])
            Jv = jumps.at(ci, cnt) * valid
            dm = dm - _place_steps(i, valid, (Jv * (sigma <= 0.5 * h))[None], KS)[:, 0]  # stages after it: continued
            dc = dc - _place_steps(i, valid, Jv[None], KS)[:, 0]
            # the jump's response Gamma_0(h - sigma) J (d - d_ref)(sigma) and, in the state phase,
            # its time moving with the phase's residual: to first order an impulse J d dtau / nu'
            # (the jump comes earlier) with the impulse response G(h - sigma), dtau at the jump
            # dtau_mid + (s - 1/2) h dtau'. With s = sigma / h and (d - d_ref)(sigma) = d_u +
            # s (d_c - d_u) (linear), a step's sum over the cells is c0 V0 + c1 V1 (V0, V1 the
            # compressions' force vectors, in the chain) with c0 = A0 + I0 (dtau - dtau' h / 2)
            # + I1 dtau' h, c1 = A1 + I1 dtau + I2 dtau' h: the cells' sums A0 = sum Gamma J,
            # A1 = sum Gamma J s, I0 = sum G J / nu', I1 = sum G J s / nu', I2 = sum G J (s - 1/2) s / nu'
            s_ = sigma / h
            gam = jnp.concatenate(_gamma(wcol, ccol, (h - sigma)[None], 0)) * Jv[None]
            parts = [gam, gam * s_[None]]
            if st.phase == "state":
                gi = jnp.concatenate(_force_col(_block_fn(wcol, ccol, (h - sigma)[None], 0))) * (Jv / rate[None])[None]
                parts += [gi, gi * s_[None], gi * ((s_ - 0.5) * s_)[None]]
            gsum = [a + _place_steps(i, valid, v, KS) for a, v in zip(gsum, parts)]
        if jumps.n_c:
            gev.append((tuple(gsum), j))
        fe, Ze = None, (None, None)
        if md.exc is not None:
            fe = _exc_force(md.exc, tau_e0[None] + rate_e[None] * rel[:, None])
            if md.exc_events:                                                # profile-force jumps
                eps_p = md.exc.eps_alpha * md.exc.lam_max
                for kind, beta_e in (("in", jnp.zeros(B)), ("out", wrap(eps_p, 1.0))):
                    _, valid, i, sigma, n = _crossings(tau_e0, rate_e, beta_e, T, h, st.n_events[j])
                    Ze = events(Ze, j, _exc_jumps(md.exc, n, kind) * valid, i, sigma, valid, 0, rate_e)
        state = st.phase == "state"
        add = lambda a, b: a if b is None else (b if a is None else a + b)
        if md.combined:
            fk = None
        if fe is not None and md.exc_nominal and state:
            chans += [(j, True, fk, rate, Zk), (j, False, fe, rate_e, (Ze[0], None))]
        else:
            f = fe if fk is None else (fk if fe is None else fk + fe)
            chans.append((j, state, f, rate, (add(Zk[0], Ze[0]), add(Zk[1], Ze[1]))))
        dk_u.append(du)
        dk_m.append(dm)
        dk_c.append(dc)
    # each channel's samples carry one point before the block: the slope at the sample times,
    # for the outputs' direct feedthrough of f at the state phase (first order, as the chain)
    slopes = tuple((j, (f[2:KS * M + 1:S * M] - f[0:KS * M - 1:S * M]) / (2 * dl), rate)
                   for j, fl, f, rate, _ in chans if fl)
    chans = [(j, fl, f[1:], rate, Z) for j, fl, f, rate, Z in chans]
    kap = plan.kappa[None, :, None]
    rows_mesh = [r // 2 for r in range(R)]
    cast = lambda a: a.astype(dt)
    xs = dict(DKu=cast(-kap * jnp.stack([dk_u[j] for j in rows_mesh], 1)),     # (KS, R, B)
              DKm=cast(-kap * jnp.stack([dk_m[j] for j in rows_mesh], 1)),
              DKc=cast(-kap * jnp.stack([dk_c[j] for j in rows_mesh], 1)),
              fs=tuple(cast(f[0:KS * M:M]) for _, _, f, _, _ in chans),          # (KS, B) f at the steps' starts
              fe=tuple(cast(f[M:KS * M + 1:M]) for _, _, f, _, _ in chans),      # and ends
              Dt=tuple(None if Z[1] is None else cast(Z[1]) for *_, Z in chans),
              gev=tuple(tuple(cast(a) for a in g_) for g_, _ in gev))
    if Lks:
        xs["Lk"] = cast(jnp.stack(Lks, 1))                                   # (KS, J, B)
    gmesh = tuple(g_[-1] for g_ in gev)
    fstart = []
    for j in range(J):
        fj = sum(f for jj, _, f, _, _ in chans if jj == j)
        fstart.append(fj[0:KS * M:S * M])
    f0s = cast(jnp.stack(fstart, 1))                                          # (K, J, B)
    # the first-order hold's response over every step of the block at once, ahead of the
    # chain: [X; b^T X; b^T X(h/2)] (KS, 2n_a + 2R, B) per channel, plus its events' corrections
    Zs = []
    for (j, _, f, _, Z), fe_ in zip(chans, xs["fe"]):
        Wm = cast(jnp.concatenate([plan.Wx[j], plan.Wd[j], plan.Wda[j]], 0))     # (2n_a + 2R, M+1)
        Fw = jnp.concatenate([cast(f[:KS * M]).reshape(KS, M, B), fe_[:, None]], 1)   # (KS, M+1, B)
        Zj = jnp.einsum("cm,kmb->kcb", Wm, Fw)
        Zs.append(Zj if Z[0] is None else Zj + cast(Z[0]))
    xs["Z"] = tuple(Zs)
    follow = tuple((ci, j, cast(1.0 / rate)) for ci, (j, fl, _, rate, _) in enumerate(chans) if fl)
    cvg = [cast(v) for v in cvgs]
    E = plan.E
    PC, G1, HmG, F = plan.PC, plan.G1, plan.HmG, plan.F
    do = cast(dr.d_o)
    bT = plan.b.astype(dt)
    b0s = [bT[2 * j][:, None] for j in range(J)]
    kap_d = cast(plan.kappa[:, None])
    w2 = cast(plan.w[:, None] ** 2)
    cm = cast(plan.c[:, None])

    def one_step(Yc, x):
        X = 0.0
        xd = 0.0
        xad = 0.0
        Xc = []
        for Z in x["Z"]:                                                      # (2n_a + 2R, B)
            Xc.append(Z[:n2])
            X = X + Z[:n2]
            xd = xd + Z[n2:n2 + R]
            xad = xad + Z[n2 + R:]
        pr = PC @ Yc                                                          # (3R + J + n_ch, B)
        du_, pE2, pE = pr[:R] + do, pr[R:2 * R] + do, pr[2 * R:3 * R] + do  # d - d_ref at the stages
        su = x["DKu"] * du_
        dEu = pE2 + xad
        sa = x["DKm"] * (dEu + G1 @ su)
        sb = x["DKm"] * (dEu + G1 @ sa)
        dc_ = pE + xd + HmG @ su + 2.0 * (G1 @ sb)
        sc = x["DKc"] * dc_
        q, p = Yc[:n_a], Yc[n_a:]
        Y1 = jnp.concatenate([E[0][:, None] * q + E[1][:, None] * p, E[2][:, None] * q + E[3][:, None] * p])
        Y1 = Y1 + F @ jnp.concatenate([su, sa + sb, sc]) + X
        dtaus = [pr[3 * R + j] - x["Lk"][j] for j in range(J)] if "Lk" in x else None
        # the residual's rate: c g . p (from the two phase rows) minus the block line's
        drates = ([(pr[3 * R + j] - pr[3 * R + J + j]) * (2.0 / h) - cvg[j] for j in range(J)]
                  if dtaus is not None else None)
        for sums, jm in zip(x["gev"], gmesh):            # the jumps of mesh jm's cells in this step
            rr = slice(2 * jm, 2 * jm + 2)
            V0 = bT[rr].T @ (-kap_d[rr] * du_[rr])                           # (n_a, B)
            V1 = bT[rr].T @ (-kap_d[rr] * (dc_[rr] - du_[rr]))
            c0, c1 = sums[0], sums[1]
            if dtaus is not None:
                I0, I1, I2 = sums[2:]
                dth = drates[jm] * h
                c0 = c0 + I0 * (dtaus[jm] - 0.5 * dth) + I1 * dth
                c1 = c1 + I1 * dtaus[jm] + I2 * dth
            Y1 = Y1 + c0 * jnp.concatenate([V0, V0]) + c1 * jnp.concatenate([V1, V1])
        for ci, j, inv_rate in follow:                 # the phase's residual to first order
            dtau = dtaus[j]
            Xq, Xp = Xc[ci][:n_a], Xc[ci][n_a:]
            fs_, fe_ = x["fs"][ci], x["fe"][ci]
            b0 = b0s[j]
            Xd = jnp.concatenate([Xp + b0 * (E[1][:, None] * fs_),
                                  -w2 * Xq - cm * Xp + b0 * (E[3][:, None] * fs_ - fe_)])
            Y1 = Y1 + Xd * (dtau * inv_rate)
            if x["Dt"][ci] is not None:
                Y1 = Y1 + x["Dt"][ci] * drates[j]
        return Y1, (pr[3 * R + 2 * J:], su, dtaus, pr[3 * R + J:3 * R + 2 * J], du_)

    slope_rates = tuple((j, cast(1.0 / rate)) for j, _, rate in slopes)
    # meshes with jumps (spur): the outputs' direct feedthrough at the sample's exact state
    # phase, from the tables (a jump between the block's line and the state phase would
    # otherwise move a whole jump into or out of a sample); smooth ones: to first order
    exact = tuple(st.phase == "state" and (bool(st.gms_cells[j]) or md.exc_events)
                  for j, md in enumerate(dr.meshes))

    def sample(Yc, x):
        # the sample's first step gives its outputs; the other S - 1 steps are a loop of their
        # own, unrolled when there are at most 2 (S copies of the step made the program long:
        # bgu spur at 20 kHz, 10 steps per sample, compiled in 24 s and ran 4 x 0.2 s in 1.9 s,
        # now 21 s and 1.2 s; docs/performance.md)
        Yc, (cy, su, dtaus, ph, dd) = one_step(Yc, jax.tree_util.tree_map(lambda a: a[0], x["steps"]))
        f0 = x["f0"]
        for (j, inv_rate), sl in zip(slope_rates, x["sl"]):              # f at the state phase
            if not exact[j]:
                f0 = f0.at[j].add(sl * dtaus[j] * inv_rate)
        for j, md in enumerate(dr.meshes):
            if exact[j]:
                tn = md.nu * x["t"]
                tau = tn + ph[j].astype(jnp.float64) + plan.cph[j] * md.u_s0
                f_j, dk_j = _force_at(md, tau[None], (tn if md.exc_nominal else tau)[None], dr.d_ref[2 * j])
                f0 = f0.at[j].set(f_j[0].astype(dt))
                su = su.at[2 * j:2 * j + 2].set(
                    (-plan.kappa[2 * j:2 * j + 2, None] * dk_j * dd[2 * j:2 * j + 2]).astype(dt))
        out = cy + plan.Cs @ su + plan.Ce @ f0
        if S > 1:
            rest = jax.tree_util.tree_map(lambda a: a[1:], x["steps"])
            Yc, _ = jax.lax.scan(lambda Y_, xx: (one_step(Y_, xx)[0], None), Yc, rest,
                                 unroll=S - 1 if S <= 3 else 1)
        return Yc, out

    steps = jax.tree_util.tree_map(lambda a: a.reshape((K, S) + a.shape[1:]), xs)
    tk = t0 + jnp.arange(K, dtype=jnp.float64) / st.fs
    Y1, out = jax.lax.scan(sample, Y.astype(dt), dict(steps=steps, f0=f0s, t=tk,
                                                       sl=tuple(cast(v) for _, v, _ in slopes)))
    return Y1, out
