"""A batched solver that does the least work per step: modal coordinates,
exact per-mode propagators, rank-R mesh coupling, the state-independent force integrated
exactly for its sampled form, engagement jumps located inside the step, and the mesh
phase following the state.

Equations (paper Eq. 1, as `ode.OdeModel`), about the rigid rotation x = theta_m(t) r + u
(r = `System.speed_ratio`: K0 r = k_in e_pinion and h . r = 0, so the motor drive cancels)
and in the modes of the cycle-averaged system (u = Phi q, Phi^T M Phi = I, Phi^T K_mean Phi
= diag(w^2), Phi^T C Phi = diag(c)):

    q'' + c q' + w^2 q = Phi^T F_const - sum_j b0_j f_j(t) + sum_r b_r s_r(t, q)

- F_const: the brake torque (and -C w r in the "absolute" damping frame); the state is
  q~ = q - q_s, q_s = Phi^T F_const / w^2, and p = q';
- rows r (two per mesh j): b0_j = Phi^T h0_j, b1_j = Phi^T h1_j (the mesh's projection
  vectors in modal coordinates); dk_j = k_m,j(tau_j) - k_mean,j (`OdeModel.g`'s split);
- f_j = dk_j d_ref,j + e_j(tau) + e_c,j(tau): the part of the mesh force that does not
  depend on the state: the GMS variation times a reference compression d_ref (the static
  compression under the load and the mean profile-error force), the profile-error force
  e and the crowning offset e_c;
- s_2j = -dk_j (d0_j - d_ref,j), s_2j+1 = -dk_j E[z^2] d1_j: what depends on the state
  (the dynamic compression and the tilt), rank R = 2J.
- Modes with b_ri = 0 on every row are never excited and are dropped.

Mesh phase tau_j = (speed_ratio w t + phase_sign u_pinion) z_j / 2 pi. phase "state" (the
Simulator's default): at the start of every block of K samples the phase and its rate are
taken from the state and the block's tables are evaluated on that straight line; the
residual dtau (the phase's curvature within the block, ~1e-4 mesh periods) enters to
first order exactly: f(tau + dtau) = f + dtau / nu' df/ds, whose response over a step is
G(0) f(h) - G(h) f(0) + B X (integration by parts; X the response to f). phase "nominal":
the rigid rotation, exactly `Simulator(phase="nominal")`.

Step (a diffrax step = one block of K output samples, S steps h each):
1. Ahead of the sequential chain, vectorised over the block and the batch:
   - f_j at M sub-samples per step, and dk at the ETDRK4 stage times (t, t + h/2, t + h);
   - engagement jumps. A GMS table's jump cell (a pair entering or leaving: the table's
     linear interpolation ramps over one cell) is integrated exactly in f_j as two slope
     discontinuities at the cell's ends, and in the chain's dk as a jump at the cell's
     centre (same zeroth and first moments); the profile-error force jumps exactly where
     a pair engages (tau integer, J = F_pair(0)) and leaves (tau = m + eps_alpha lam_max,
     J = -F_pair(end)). Stage and sub-sample values after an event continue the function
     from before it, and the event's exact response J Gamma_0(h - sigma) (a jump) or
     A Gamma_1(h - sigma) (a kink), Gamma_k(tau) = tau^(k+1) phi_(k+1)(B tau) [0; 1], is
     added (the variation-of-constants integrals of (s - sigma)_+^k, Hochbruck &
     Ostermann 2010, Acta Numerica 19, Eq. 2.9).
2. Also ahead of the chain, for every step of the block at once: the first-order hold of
   the f_j samples, y(h) = sum_m W_m f_m (W_m from phi_1, phi_2 of the mode blocks over
   h / M: one (2n + 2R) x (M + 1) product giving the increment and its projections), and
   the steps' sums over the GMS jump cells' responses (`_macro_step`).
3. The chain, per step: ETDRK4 (Cox & Matthews 2002,
   J. Comput. Phys. 176, Eqs. 26-29) of the rank-R coupling carried out in the projected
   space: P = [b^T; b^T E(h/2); b^T E(h)] (one (3R x 2n) product) gives the compressions
   at all four stages, G1 = b^T Q b and H = b^T E(h/2) Q b (R x R) the stages' feedback,
   and y1 = E y0 + F [s_u; s_a + s_b; s_c] + X (one (2n x 3R) product) the update.

`ModalETDRK4` is a `diffrax.AbstractSolver` driven by `diffrax.diffeqsolve` with `StepTo`
on the block grid (exact reverse-mode gradients with `RecursiveCheckpointAdjoint`); the
block's output samples are part of the solver state, and are what is saved.
docs/performance.md has the measured accuracy and throughput.

The package's modules, one idea each: `_algebra` (the per-mode 2 x 2 algebra), `_events`
(GMS tables, their jump cells and crossings), `_plan` (the static configuration and the
draw-independent plan), `_draws` (per-draw data and the state-independent force), `_step`
(one block), `_diffrax` (the term and the solver for `diffrax.diffeqsolve`), `_solver`
(`ModalSolver`, `fast_run_batch`).
"""
from ._algebra import _gamma
from ._diffrax import ModalETDRK4, ModalTerm
from ._draws import excitation_has_jumps
from ._events import BatchedGMS, gms_jump_cells
from ._plan import PHASES, _build_plan
from ._solver import ModalSolver, fast_run_batch

__all__ = ["ModalSolver", "ModalETDRK4", "ModalTerm", "BatchedGMS", "fast_run_batch", "gms_jump_cells",
           "PHASES"]
