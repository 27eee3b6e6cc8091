"""eq. dyn1 integrated over one tick, with the event trigger located on the way: the compiled core of
:meth:`etc_agent.coordination.coordinator.Coordinator.advance` (``network.jit``): :func:`advance` for one
agent, :func:`advance_rows` for the rows of a batch (``etc_agent.coordination.batch``).

From the state ``(t, gamma, gamma')`` to ``t_end`` (the module docstring of ``coordinator.py`` states
the rules): RK4 sub-steps of at most ``substep_s`` that land on every digraph switch, pace change and
periodic sampling instant; at each RK stage the vehicle's measured position extrapolated with its
velocity, ``p_d(gamma)`` and ``p_d'(gamma)`` (``bezier_into``), the in-neighbours' estimates in closed
form (``estimator.propagate``), eq. alpha and eq. dyn1 (``law``); ``gamma' >= 0``, ``gamma``
nondecreasing and at most ``t_f``; after each sub-step the trigger on the own estimator's error, and on
an event the instant by bisection to ``event_tol_s``, the state integrated to it and sampled there.

The arrays: ``state`` = ``(t, gamma, gamma', gamma'', alpha, own sample t_k, gamma_k, gamma'_k)``
(``S_*``); ``meas`` = ``(t_meas, p, v)``; ``est[j]`` = peer j's latest sample ``(t_k, gamma_k,
gamma'_k)``; ``nbrs[d, :n_nbrs[d]]`` the in-neighbours in digraph ``d`` of the schedule; ``law`` the
``L_*`` constants; ``pace`` the pace's ``(starts, values, refs)``; ``trig`` the trigger's ``params()``;
``path`` the arguments of ``bezier_into`` of ``[p_d, p_d']``; ``samples`` receives the samples taken.
"""

from __future__ import annotations

import math

from etc_agent.coordination.estimator import desired_pace, propagate
from etc_agent.coordination.law import alpha, gamma_ddot
from etc_agent.coordination.trigger import EVENT, trigger_fires, trigger_next_forced
from etc_agent.planning.bezier import bezier_into
from network.jit import kernel
from network.topology.schedule import digraph_slot, schedule_index, switch_instant

S_T, S_GAMMA, S_GAMMA_DOT, S_GAMMA_DDOT, S_ALPHA, S_OWN = 0, 1, 2, 3, 4, 5
STATE_SIZE = 8
#: ``law``: a, b, eta, the regulation gain k, t_f, the sub-step, the event tolerance.
L_A, L_B, L_ETA, L_K, L_TF, L_SUBSTEP, L_EVENT_TOL = range(7)


@kernel(inline=True)
def rhs(t, g, gd, d, meas, est, nbrs, n_nbrs, law, pace, path, jet):  # noqa: ANN001, ANN201
    """(gamma'', alpha) at ``t`` for ``(gamma, gamma') = (g, gd)`` with the in-neighbours of digraph
    ``d``: eq. alpha on the extrapolated measurement and eq. dyn1 on the closed-form estimates."""
    starts, values, refs = pace
    p, tay, comb, k, mk, t0, inv_dt = path
    bezier_into(p, tay, comb, k, mk, t0, inv_dt, g, jet)
    dt = t - meas[0]
    a_i = alpha(
        jet[3], jet[4], jet[5], meas[1] + meas[4] * dt - jet[0], meas[2] + meas[5] * dt - jet[1],
        meas[3] + meas[6] * dt - jet[2], law[L_ETA],
    )  # fmt: skip
    b, k_reg, t_f = law[L_B], law[L_K], law[L_TF]
    coupling = 0.0
    for n in range(n_nbrs[d]):
        j = nbrs[d, n]
        ghat, _ = propagate(b, k_reg, t_f, starts, values, refs, est[j, 0], est[j, 1], est[j, 2], t)
        coupling += g - ghat
    pace_i = desired_pace(k_reg, starts, values, refs, t, g)
    return gamma_ddot(gd, pace_i, coupling, a_i, law[L_A], b), a_i


@kernel
def rk4(t0, h, g, gd, d, meas, est, nbrs, n_nbrs, law, pace, path, jet):  # noqa: ANN001, ANN201
    """One RK4 step of (gamma, gamma') from ``(g, gd)`` at ``t0``; clamps to gamma' >= 0, gamma <= t_f."""
    if h <= 0.0:
        return g, gd
    t_f = law[L_TF]
    k1g, k1v = gd, rhs(t0, g, gd, d, meas, est, nbrs, n_nbrs, law, pace, path, jet)[0]
    k2g = gd + 0.5 * h * k1v
    k2v = rhs(
        t0 + 0.5 * h, min(g + 0.5 * h * k1g, t_f), k2g, d, meas, est, nbrs, n_nbrs, law, pace, path, jet
    )[0]
    k3g = gd + 0.5 * h * k2v
    k3v = rhs(
        t0 + 0.5 * h, min(g + 0.5 * h * k2g, t_f), k3g, d, meas, est, nbrs, n_nbrs, law, pace, path, jet
    )[0]
    k4g = gd + h * k3v
    k4v = rhs(t0 + h, min(g + h * k3g, t_f), k4g, d, meas, est, nbrs, n_nbrs, law, pace, path, jet)[0]
    g1 = g + h / 6.0 * (k1g + 2 * k2g + 2 * k3g + k4g)
    gd1 = gd + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
    gd1 = max(gd1, 0.0)
    g1 = max(g1, g)
    if g1 >= t_f:
        return t_f, 0.0
    return g1, gd1


@kernel
def own_error(state, law, pace, t, g):  # noqa: ANN001, ANN201
    """e_i = ghat_i(t) - gamma at ``t``, from the own latest sample."""
    starts, values, refs = pace
    o = S_OWN
    ghat, _ = propagate(
        law[L_B], law[L_K], law[L_TF], starts, values, refs, state[o], state[o + 1], state[o + 2], t
    )
    return ghat - g


@kernel
def advance(state, t_end, meas, est, nbrs, n_nbrs, law, pace, trig, sched, path, jet, samples):  # noqa: ANN001, ANN201
    """Integrate ``state`` to ``t_end`` (the module docstring); the samples taken go to ``samples``
    (each ``(t_k, gamma, gamma')``, also the new own sample in ``state``).  Returns ``(n, done)``: the
    samples written, and False when ``samples`` filled up before ``t_end`` (call again to go on).
    ``sched`` = ``(kind, slot_s, times, n_digraphs)`` (``ScheduleTables``)."""
    kind, slot_s, times, n_digraphs = sched
    t_f, substep = law[L_TF], law[L_SUBSTEP]
    event_driven = trig[0] == EVENT
    t, g, gd = state[S_T], state[S_GAMMA], state[S_GAMMA_DOT]
    n = 0
    done = True
    while t < t_end - 1e-12 and not g >= t_f:
        if n == samples.shape[0]:
            done = False
            break
        t0 = t
        grid = (math.floor(t0 / substep + 1e-9) + 1) * substep
        k = schedule_index(kind, slot_s, times, t0)
        t1 = min(t_end, grid, switch_instant(kind, slot_s, times, k + 1), trigger_next_forced(trig, t0))
        starts = pace[0]
        for i in range(1, starts.shape[0]):
            if t0 < starts[i] < t1:
                t1 = min(t1, starts[i])
        d = digraph_slot(kind, n_digraphs, k)
        g1, gd1 = rk4(t0, t1 - t0, g, gd, d, meas, est, nbrs, n_nbrs, law, pace, path, jet)
        if event_driven and trigger_fires(trig, own_error(state, law, pace, t1, g1), t1):
            lo, hi = t0, t1
            while hi - lo > law[L_EVENT_TOL]:
                mid = 0.5 * (lo + hi)
                gm, _ = rk4(t0, mid - t0, g, gd, d, meas, est, nbrs, n_nbrs, law, pace, path, jet)
                if trigger_fires(trig, own_error(state, law, pace, mid, gm), mid):
                    hi = mid
                else:
                    lo = mid
            g, gd = rk4(t0, hi - t0, g, gd, d, meas, est, nbrs, n_nbrs, law, pace, path, jet)
            t = hi
        else:
            g, gd, t = g1, gd1, t1
            if event_driven or abs(trigger_next_forced(trig, t1 - 1e-6) - t1) >= 1e-9:
                continue
        samples[n, 0], samples[n, 1], samples[n, 2] = t, g, gd
        state[S_OWN], state[S_OWN + 1], state[S_OWN + 2] = t, g, gd
        n += 1
    state[S_T], state[S_GAMMA], state[S_GAMMA_DOT] = t, g, gd
    if done:
        if g >= t_f:
            state[S_T] = t = max(t, t_end)
        d = digraph_slot(kind, n_digraphs, schedule_index(kind, slot_s, times, t))
        state[S_GAMMA_DDOT], state[S_ALPHA] = rhs(t, g, gd, d, meas, est, nbrs, n_nbrs, law, pace, path, jet)
    return n, done


@kernel
def advance_rows(
    states,
    t_end,
    meas,
    est,
    nbrs,
    n_nbrs,
    law,
    pace,
    trig,
    sched,
    p,
    taylor,
    comb,
    k,
    mk,
    p_at,
    taylor_at,
    t0,
    inv_dt,
    jet,
    samples,
    n_out,
    done_out,
):  # noqa: ANN001, ANN201
    """:func:`advance` for every row ``i`` (agent ``i`` of a batch): its arrays are rows of the batch's
    (``states[i]``, ``meas[i]``, ...), its path's control points rows ``p_at[i] .. p_at[i + 1] - 1`` of
    ``p`` (and ``comb``, ``k``, ``mk``), its Taylor rows ``taylor_at[i] ..`` of ``taylor``; the pace and
    the schedule are the fleet's.  ``(n, done)`` of row ``i`` go to ``n_out[i]``, ``done_out[i]``."""
    for i in range(states.shape[0]):
        a, b, c = p_at[i], p_at[i + 1], taylor_at[i]
        path = (p[a:b], taylor[c : taylor_at[i + 1]], comb[a:b], k[a:b], mk[a:b], t0[i], inv_dt[i])
        n_out[i], done_out[i] = advance(
            states[i], t_end, meas[i], est[i], nbrs[i], n_nbrs[i], law[i], pace, trig[i], sched, path, jet[i],
            samples[i],
        )  # fmt: skip
